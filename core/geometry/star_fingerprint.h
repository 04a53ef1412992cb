// A fingerprint of everything one vertex's optimization in InteriorSmoothing reads: its star's
// tets (corner ids in order, labels, corner positions bit for bit), its class, closest-point
// hint and input patch/curve, and for an interface vertex its interface triangles with their
// corners' classes, hints, patches and curve edges. The optimization is a pure function of that
// state and the options (folded in as `salt`): a vertex it left where it was, with an unchanged
// hint, and whose fingerprint is the same when it is visited again, would be left there again.
// 64 bits (splitmix64 rounds): a false match needs a collision, about visits / 2^64 per run.
#pragma once

#include <cstdint>

#include "core/geometry/move_guard.h"

namespace tetflow {

uint64_t StarFingerprint(const GeomContext& ctx, int32_t v, uint64_t salt);

// The salt for a set of options: the string and the context's global parameters a move reads
// (dihedral floor, interface distance bound).
uint64_t FingerprintSalt(const GeomContext& ctx, const std::string& options_key);

}  // namespace tetflow
