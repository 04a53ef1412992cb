"""/metrics scraped and parsed by a real Prometheus text-format parser (python3-prometheus-client):
the families are there with their types, and the counters move as a job runs."""
import pytest

import harness
from harness import Server

parser = pytest.importorskip(
    "prometheus_client.parser",
    reason="Debian's python3-prometheus-client is not installed (scripts/install-deps installs it)")


@pytest.fixture(scope="module")
def server():
    s = Server(http=True)
    yield s
    s.stop()


def scrape(server):
    status, headers, body = server.get("/metrics")
    assert status == 200 and headers["Content-Type"].startswith("text/plain; version=0.0.4"), (status, headers)
    families = {f.name: f for f in parser.text_string_to_metric_families(body.decode())}
    samples = {}
    for f in families.values():
        for s in f.samples:
            samples[(s.name, tuple(sorted(s.labels.items())))] = s.value
    return families, samples


def value(samples, name, **labels):
    return samples.get((name, tuple(sorted(labels.items()))), 0.0)


def total(samples, name, **labels):
    """Sum over the samples of `name` whose labels include `labels`."""
    want = set(labels.items())
    return sum(v for (n, l), v in samples.items() if n == name and want <= set(l))


def test_metrics_families_and_counters_move_as_a_job_runs(server, tmp_path):
    _, before = scrape(server)
    mesh = harness.example_mesh(tmp_path / "m.mesh")
    job = server.submit(mesh, "--outer-iterations", "1", "--threads", "1")
    final = server.wait_state(job)
    assert final["state"] == "SUCCEEDED"
    families, after = scrape(server)
    # Every family, with its type (a labelled family appears with its first series).
    expected = {"tetflow_jobs": "gauge", "tetflow_queue_depth": "gauge", "tetflow_jobs_running": "gauge",
                "tetflow_job_transitions": "counter", "tetflow_job_duration_seconds": "histogram",
                "tetflow_step_duration_seconds": "histogram", "tetflow_received_bytes": "counter",
                "tetflow_sent_bytes": "counter", "tetflow_grpc_requests": "counter",
                "tetflow_http_requests": "counter", "tetflow_engine_threads_busy": "gauge",
                "tetflow_engine_threads": "gauge"}
    for name, kind in expected.items():
        assert name in families, "%s missing; families: %s" % (name, sorted(families))
        assert families[name].type == kind, (name, families[name].type)

    assert value(after, "tetflow_job_transitions_total", state="SUCCEEDED") == \
        value(before, "tetflow_job_transitions_total", state="SUCCEEDED") + 1
    assert value(after, "tetflow_jobs", state="SUCCEEDED") == value(before, "tetflow_jobs", state="SUCCEEDED") + 1
    r = server.cli("watch", job, "--json")
    steps = sum(1 for l in r.stdout.splitlines() if '"type":"step"' in l)
    assert steps > 3
    assert total(after, "tetflow_step_duration_seconds_count") == total(before, "tetflow_step_duration_seconds_count") + steps
    assert value(after, "tetflow_job_duration_seconds_count", outcome="SUCCEEDED") == \
        value(before, "tetflow_job_duration_seconds_count", outcome="SUCCEEDED") + 1
    assert value(after, "tetflow_grpc_requests_total", method="/tetflow.v1.Tetflow/SubmitJob", code="OK") == \
        value(before, "tetflow_grpc_requests_total", method="/tetflow.v1.Tetflow/SubmitJob", code="OK") + 1
    # The mesh file went in over gRPC (plus the header and framing of the messages).
    grown = value(after, "tetflow_received_bytes_total", transport="grpc") - value(before, "tetflow_received_bytes_total", transport="grpc")
    assert grown >= mesh.stat().st_size, (grown, mesh.stat().st_size)
    assert value(after, "tetflow_sent_bytes_total", transport="grpc") > value(before, "tetflow_sent_bytes_total", transport="grpc")
    assert value(after, "tetflow_http_requests_total", route="/metrics", code="200") >= 1
    assert value(after, "tetflow_engine_threads_busy") == 0  # nothing runs now
    assert value(after, "tetflow_jobs_running") == 0 and value(after, "tetflow_queue_depth") == 0
    # A refused call is counted with its code.
    r = server.cli("get", "j-no-such-job")
    assert r.returncode == 3
    _, later = scrape(server)
    assert value(later, "tetflow_grpc_requests_total", method="/tetflow.v1.Tetflow/GetJob", code="NOT_FOUND") >= 1
