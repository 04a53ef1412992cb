// VTK XML unstructured grid (.vtu): a purpose-built scanner for the subset meshers and
// ParaView write (one Piece; DataArray in ascii, inline base64 binary optionally
// zlib-compressed with vtkZLibDataCompressor, or appended raw/base64 data), not a general XML
// parser. The label is the cell array named label, material, medit:ref, gmsh:physical or
// CellEntityIds (in that order of preference); written as Int32 "label".
#include <zlib.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>

#include "absl/strings/ascii.h"
#include "absl/strings/escaping.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "core/io/array_decode.h"
#include "core/io/binary_reader.h"
#include "core/io/formats.h"
#include "core/io/status_macros.h"
#include "core/io/text_scanner.h"
#include "core/io/vtk_cells.h"

namespace tetflow::io {
namespace {

struct Tag {
  size_t begin = 0, end = 0;  // [begin, end) of "<...>"
  bool self_closing = false;
  std::map<std::string, std::string> attrs;
};

class VtuReader {
 public:
  VtuReader(absl::string_view data, const std::string& path, ParsedMesh* out,
            DecodeBudget* budget)
      : data_(data), path_(path), out_(out), budget_(budget ? budget : &unlimited_) {}
  absl::Status Run();

 private:
  // Line of a byte position, counted on from the last position asked (positions mostly grow).
  size_t LineOf(size_t pos) const {
    pos = std::min(pos, data_.size());
    if (pos < line_pos_) line_pos_ = 0, line_at_ = 1;
    line_at_ += std::count(data_.data() + line_pos_, data_.data() + pos, '\n');
    line_pos_ = pos;
    return line_at_;
  }
  absl::Status ErrorAt(size_t pos, absl::string_view what) const {
    return absl::InvalidArgumentError(absl::StrCat(path_, ":", LineOf(pos), ": ", what));
  }
  // Finds the next "<name" tag at or after `from` and before `limit`; parses its attributes.
  absl::Status FindTag(absl::string_view name, size_t from, size_t limit, Tag* tag, bool* found);
  // Decodes a DataArray's values as doubles / int64 (whichever T is).
  template <typename T>
  absl::Status Decode(const Tag& tag, size_t content_end, std::vector<T>* out,
                      std::vector<uint64_t>* where = nullptr);
  absl::Status Inflate(absl::string_view b64, size_t pos, std::string* raw);
  // Reserves `bytes` of decoded output from the budget (RESOURCE_EXHAUSTED naming line `pos`).
  absl::Status TakeBudget(uint64_t bytes, size_t pos, absl::string_view what) {
    return budget_->Take(bytes, absl::StrCat(path_, ":", LineOf(pos)), what);
  }
  // Inflates `nb` zlib blocks of `comp` whose sizes are in header `h` (after 3 words).
  absl::Status InflateBlocks(absl::string_view comp, const std::string& h, uint64_t nb,
                             uint64_t bs, uint64_t last, size_t pos, std::string* raw);
  template <typename T>
  absl::Status FromRaw(const std::string& raw, absl::string_view type, size_t pos,
                       std::vector<T>* out);

  absl::string_view data_;
  std::string path_;
  ParsedMesh* out_;
  DecodeBudget unlimited_{0};
  DecodeBudget* budget_;  // what base64 and zlib blocks may decode to, in total
  bool big_endian_ = false, compressed_ = false;
  size_t header_size_ = 4;
  size_t structure_end_ = 0;   // start of <AppendedData>, or the data's end
  size_t appended_start_ = 0;  // first byte after '_' in <AppendedData>
  bool appended_base64_ = false, have_appended_ = false;
  std::vector<uint64_t> appended_offsets_;  // sorted offsets of every appended array
  mutable size_t line_pos_ = 0, line_at_ = 1;  // LineOf's memo
};

absl::Status VtuReader::FindTag(absl::string_view name, size_t from, size_t limit, Tag* tag,
                                bool* found) {
  *found = false;
  const std::string open = absl::StrCat("<", name);
  size_t p = from;
  for (;;) {
    p = data_.find(open, p);
    if (p == absl::string_view::npos || p >= limit) return absl::OkStatus();
    const char c = p + open.size() < data_.size() ? data_[p + open.size()] : '\0';
    if (c == ' ' || c == '>' || c == '/' || c == '\n' || c == '\t' || c == '\r') break;
    p += open.size();
  }
  tag->begin = p;
  tag->attrs.clear();
  size_t q = p + open.size();
  for (;;) {
    while (q < data_.size() && TextScanner::IsSpace(data_[q])) ++q;
    if (q >= data_.size()) return ErrorAt(p, absl::StrCat("unterminated <", name, "> tag"));
    if (data_[q] == '>') {
      tag->end = q + 1;
      tag->self_closing = false;
      break;
    }
    if (data_[q] == '/' && q + 1 < data_.size() && data_[q + 1] == '>') {
      tag->end = q + 2;
      tag->self_closing = true;
      break;
    }
    const size_t k = q;
    while (q < data_.size() && data_[q] != '=' && !TextScanner::IsSpace(data_[q]) && data_[q] != '>') ++q;
    const std::string key(data_.substr(k, q - k));
    while (q < data_.size() && TextScanner::IsSpace(data_[q])) ++q;
    if (q >= data_.size() || data_[q] != '=')
      return ErrorAt(q, absl::StrCat("attribute '", key.substr(0, 40), "' of <", name, "> has no value"));
    ++q;
    while (q < data_.size() && TextScanner::IsSpace(data_[q])) ++q;
    if (q >= data_.size() || (data_[q] != '"' && data_[q] != '\''))
      return ErrorAt(q, absl::StrCat("attribute '", key.substr(0, 40), "' is not quoted"));
    const char quote = data_[q++];
    const size_t v = q;
    while (q < data_.size() && data_[q] != quote) ++q;
    if (q >= data_.size()) return ErrorAt(v, "unterminated attribute value");
    tag->attrs[key] = std::string(data_.substr(v, q - v));
    ++q;
  }
  *found = true;
  return absl::OkStatus();
}

size_t TypeSize(absl::string_view t) {
  if (t == "Int8" || t == "UInt8") return 1;
  if (t == "Int16" || t == "UInt16") return 2;
  if (t == "Int32" || t == "UInt32" || t == "Float32") return 4;
  if (t == "Int64" || t == "UInt64" || t == "Float64") return 8;
  return 0;
}

// The type of a DataArray (TypeSize(t) != 0).
ValueType TypeOf(absl::string_view t) {
  if (t == "Int8") return ValueType::kInt8;
  if (t == "UInt8") return ValueType::kUInt8;
  if (t == "Int16") return ValueType::kInt16;
  if (t == "UInt16") return ValueType::kUInt16;
  if (t == "Int32") return ValueType::kInt32;
  if (t == "UInt32") return ValueType::kUInt32;
  if (t == "Int64") return ValueType::kInt64;
  if (t == "UInt64") return ValueType::kUInt64;
  if (t == "Float32") return ValueType::kFloat32;
  return ValueType::kFloat64;
}

template <typename T>
absl::Status VtuReader::FromRaw(const std::string& raw, absl::string_view type, size_t pos,
                                std::vector<T>* out) {
  const size_t size = TypeSize(type);
  if (raw.size() % size != 0)
    return ErrorAt(pos, absl::StrCat("binary data of ", raw.size(), " bytes is not a whole number of ",
                                     type, " values"));
  const bool swap = big_endian_ != (std::endian::native == std::endian::big);
  const size_t n = raw.size() / size;
  out->resize(n);
  const int64_t bad = ConvertValues(raw.data(), n, TypeOf(type), swap, out->data());
  if (bad >= 0) return ErrorAt(pos, absl::StrCat("non-finite value (value ", bad, ")"));
  return absl::OkStatus();
}

// Reads one header integer (UInt32 or UInt64) from decoded bytes.
uint64_t HeaderWord(const std::string& b, size_t i, size_t size, bool swap) {
  if (size == 4) {
    uint32_t v;
    std::memcpy(&v, b.data() + i * 4, 4);
    return swap ? ByteSwap(v) : v;
  }
  uint64_t v;
  std::memcpy(&v, b.data() + i * 8, 8);
  return swap ? ByteSwap(v) : v;
}

// The base64 text without whitespace: a view of `s` trimmed when no whitespace is inside it
// (as writers put one array on one line), else a copy into `storage`.
absl::string_view StripSpace(absl::string_view s, std::string* storage) {
  while (!s.empty() && TextScanner::IsSpace(s.front())) s.remove_prefix(1);
  while (!s.empty() && TextScanner::IsSpace(s.back())) s.remove_suffix(1);
  if (std::none_of(s.begin(), s.end(), TextScanner::IsSpace)) return s;
  storage->clear();
  storage->reserve(s.size());
  for (char c : s)
    if (!TextScanner::IsSpace(c)) *storage += c;
  return *storage;
}

absl::Status VtuReader::Inflate(absl::string_view b64_in, size_t pos, std::string* raw) {
  const bool swap = big_endian_ != (std::endian::native == std::endian::big);
  std::string stripped;
  const absl::string_view b64 = StripSpace(b64_in, &stripped);
  const size_t hs = header_size_;
  TF_RETURN_IF_ERROR(TakeBudget(b64.size() / 4 * 3 + 3, pos, "the base64 data"));
  if (!compressed_) {
    raw->clear();
    if (DecodeBase64(b64, raw) && raw->size() >= hs) {
      const uint64_t n = HeaderWord(*raw, 0, hs, swap);
      if (n <= raw->size() - hs) {
        raw->erase(0, hs);
        raw->resize(n);
        return absl::OkStatus();
      }
    }
    // Header and data encoded separately.
    const size_t hchars = (hs + 2) / 3 * 4;
    std::string h;
    if (b64.size() < hchars || !DecodeBase64(b64.substr(0, hchars), &h) || h.size() < hs)
      return ErrorAt(pos, "bad base64 data (header)");
    const uint64_t n = HeaderWord(h, 0, hs, swap);
    raw->clear();
    if (!DecodeBase64(b64.substr(hchars), raw)) return ErrorAt(pos, "bad base64 data");
    if (n != raw->size())
      return ErrorAt(pos, absl::StrCat("binary header says ", n, " bytes but the data holds ",
                                       raw->size(), " (truncated?)"));
    return absl::OkStatus();
  }
  // Compressed: header [nblocks, blocksize, lastsize, csize...] then the compressed blocks.
  const size_t first_chars = (3 * hs + 2) / 3 * 4;
  std::string h3;
  if (b64.size() < first_chars || !DecodeBase64(b64.substr(0, first_chars), &h3) ||
      h3.size() < 3 * hs)
    return ErrorAt(pos, "bad base64 data (compression header)");
  const uint64_t nb = HeaderWord(h3, 0, hs, swap);
  const uint64_t bs = HeaderWord(h3, 1, hs, swap);
  const uint64_t last = HeaderWord(h3, 2, hs, swap);
  if (nb > b64.size() / 2 || bs > (1u << 30))
    return ErrorAt(pos, absl::StrCat("compression header (", nb, " blocks of ", bs,
                                     " bytes) does not fit the data"));
  const size_t hbytes = (3 + nb) * hs;
  const size_t hchars = (hbytes + 2) / 3 * 4;
  std::string h;
  if (b64.size() < hchars || !DecodeBase64(b64.substr(0, hchars), &h) || h.size() < hbytes)
    return ErrorAt(pos, "bad base64 data (compression header)");
  std::string comp;
  if (!DecodeBase64(b64.substr(hchars), &comp)) return ErrorAt(pos, "bad base64 data");
  return InflateBlocks(comp, h, nb, bs, last, pos, raw);
}

absl::Status VtuReader::InflateBlocks(absl::string_view comp, const std::string& h, uint64_t nb,
                                      uint64_t bs, uint64_t last, size_t pos, std::string* raw) {
  const bool swap = big_endian_ != (std::endian::native == std::endian::big);
  const size_t hs = header_size_;
  // Every block's place is checked first; the blocks are then inflated in parallel, each into
  // its own slice of the output.
  std::vector<uint64_t> in_at(nb + 1, 0), out_at(nb + 1, 0);
  for (uint64_t i = 0; i < nb; ++i) {
    const uint64_t cs = HeaderWord(h, 3 + i, hs, swap);
    const uint64_t us = (i + 1 == nb && last != 0) ? last : bs;
    if (cs > comp.size() - in_at[i])
      return ErrorAt(pos, absl::StrCat("compressed block ", i, " runs past the data (truncated?)"));
    if (us > cs * 1100 + 1024)  // zlib never expands more than about 1032:1
      return ErrorAt(pos, absl::StrCat("compressed block ", i, " of ", cs, " bytes claims ", us,
                                       " uncompressed bytes, more than zlib can produce"));
    in_at[i + 1] = in_at[i] + cs;
    out_at[i + 1] = out_at[i] + us;
  }
  // The output is zero-filled at the size the header claims: that size is checked first.
  TF_RETURN_IF_ERROR(TakeBudget(out_at[nb], pos, absl::StrCat("the ", nb, " zlib blocks")));
  raw->resize(out_at[nb]);
  int64_t first_bad = static_cast<int64_t>(nb);
  std::vector<int> rc(nb, Z_OK);
#pragma omp parallel for schedule(dynamic, 16) reduction(min : first_bad)
  for (int64_t i = 0; i < static_cast<int64_t>(nb); ++i) {
    const uint64_t us = out_at[i + 1] - out_at[i];
    uLongf dest = us;
    rc[i] = uncompress(reinterpret_cast<Bytef*>(raw->data() + out_at[i]), &dest,
                       reinterpret_cast<const Bytef*>(comp.data() + in_at[i]),
                       in_at[i + 1] - in_at[i]);
    if (rc[i] != Z_OK || dest != us) first_bad = std::min<int64_t>(first_bad, i);
  }
  if (first_bad < static_cast<int64_t>(nb))
    return ErrorAt(pos, absl::StrCat("zlib block ", first_bad, " is corrupt (", zError(rc[first_bad]), ")"));
  return absl::OkStatus();
}

template <typename T>
absl::Status VtuReader::Decode(const Tag& tag, size_t content_end, std::vector<T>* out,
                               std::vector<uint64_t>* where) {
  auto get = [&](const char* k) {
    auto it = tag.attrs.find(k);
    return it == tag.attrs.end() ? std::string() : it->second;
  };
  const std::string type = get("type");
  if (TypeSize(type) == 0)
    return ErrorAt(tag.begin, absl::StrCat("DataArray type '", type.substr(0, 40), "' is not supported"));
  const std::string format = get("format").empty() ? "ascii" : get("format");
  if (format == "ascii") {
    const absl::string_view content = data_.substr(tag.end, content_end - tag.end);
    TextScanner sc(content, path_);
    const size_t base_line = LineOf(tag.end);
    out->clear();
    // Values are separated by whitespace: at most (size + 1) / 2 of them. Capacity is address
    // space only until written, and saves the copies of growing.
    const size_t most = (content.size() + 1) / 2;
    out->reserve(most);
    if (where) where->reserve(most);
    const bool is_float = type[0] == 'F';
    while (sc.More()) {
      if (is_float || std::is_floating_point_v<T>) {
        double d;
        if (auto s = sc.Double(&d, "a value"); !s.ok())
          return ErrorAt(tag.end, absl::StrCat("line ", base_line + sc.line() - 1, " of the array: ", s.message()));
        out->push_back(static_cast<T>(d));
      } else {
        int64_t x;
        if (auto s = sc.Int(&x, "an integer value"); !s.ok())
          return ErrorAt(tag.end, s.message());
        out->push_back(static_cast<T>(x));
      }
      if (where) where->push_back(base_line + sc.line() - 1);
    }
    return absl::OkStatus();
  }
  std::string raw;
  if (format == "binary") {
    TF_RETURN_IF_ERROR(Inflate(data_.substr(tag.end, content_end - tag.end), tag.begin, &raw));
  } else if (format == "appended") {
    if (!have_appended_) return ErrorAt(tag.begin, "format=\"appended\" but no <AppendedData>");
    uint64_t off = 0;
    if (!absl::SimpleAtoi(get("offset"), &off)) return ErrorAt(tag.begin, "bad or missing offset");
    if (off >= data_.size() - appended_start_) return ErrorAt(tag.begin, "offset past the appended data");
    const size_t start = appended_start_ + off;
    if (appended_base64_) {
      // The run ends where the next array's run begins, or at the end of the appended text.
      size_t e = start;
      while (e < data_.size() && data_[e] != '<') ++e;
      auto next = std::upper_bound(appended_offsets_.begin(), appended_offsets_.end(), off);
      if (next != appended_offsets_.end()) e = std::min<size_t>(e, appended_start_ + *next);
      TF_RETURN_IF_ERROR(Inflate(data_.substr(start, e - start), tag.begin, &raw));
    } else {
      const bool swap = big_endian_ != (std::endian::native == std::endian::big);
      const size_t hs = header_size_;
      const std::string rest(data_.substr(start, std::min<size_t>(data_.size() - start, 64)));
      if (rest.size() < hs) return ErrorAt(tag.begin, "appended data truncated");
      if (!compressed_) {
        const uint64_t n = HeaderWord(rest, 0, hs, swap);
        if (n > data_.size() - start - hs) return ErrorAt(tag.begin, "appended data truncated");
        raw = std::string(data_.substr(start + hs, n));
      } else {
        if (rest.size() < 3 * hs) return ErrorAt(tag.begin, "appended data truncated");
        const uint64_t nb = HeaderWord(rest, 0, hs, swap);
        const uint64_t bs = HeaderWord(rest, 1, hs, swap);
        const uint64_t last = HeaderWord(rest, 2, hs, swap);
        // The header (3 + nb words) and every block must lie inside the data.
        if (nb > (data_.size() - start) / hs - 3)
          return ErrorAt(tag.begin, absl::StrCat("appended data truncated (a header of ", nb,
                                                 " compressed blocks runs past the end)"));
        const std::string h(data_.substr(start, (3 + nb) * hs));
        const size_t first = start + (3 + nb) * hs;
        uint64_t total = 0;
        for (uint64_t i = 0, at = first; i < nb; ++i) {
          const uint64_t cs = HeaderWord(h, 3 + i, hs, swap);
          const uint64_t us = (i + 1 == nb && last != 0) ? last : bs;
          if (cs > data_.size() - at || us > (1u << 30))
            return ErrorAt(tag.begin, absl::StrCat("appended compressed block ", i,
                                                   " runs past the end of the data (truncated?)"));
          if (us > cs * 1100 + 1024)
            return ErrorAt(tag.begin, "a compressed block claims more bytes than zlib can produce");
          at += cs;
          total += us;
        }
        TF_RETURN_IF_ERROR(TakeBudget(total, tag.begin, absl::StrCat("the ", nb, " zlib blocks")));
        raw.reserve(total);
        for (uint64_t i = 0, at = first; i < nb; ++i) {
          const uint64_t cs = HeaderWord(h, 3 + i, hs, swap);
          const uint64_t us = (i + 1 == nb && last != 0) ? last : bs;
          const size_t old = raw.size();
          raw.resize(old + us);
          uLongf dest = us;
          const int rc = uncompress(reinterpret_cast<Bytef*>(raw.data() + old), &dest,
                                    reinterpret_cast<const Bytef*>(data_.data() + at), cs);
          if (rc != Z_OK || dest != us) return ErrorAt(tag.begin, "corrupt zlib block");
          at += cs;
        }
      }
    }
  } else {
    return ErrorAt(tag.begin, absl::StrCat("DataArray format '", format.substr(0, 40), "' is not supported"));
  }
  TF_RETURN_IF_ERROR(FromRaw(raw, type, tag.begin, out));
  if (where) where->assign(out->size(), tag.begin);
  return absl::OkStatus();
}

absl::Status VtuReader::Run() {
  out_->format = MeshFormat::kVtu;
  out_->index_base = 0;
  Tag root;
  bool found;
  const size_t head = std::min<size_t>(data_.size(), 4096);
  TF_RETURN_IF_ERROR(FindTag("VTKFile", 0, head, &root, &found));
  if (!found) {
    TF_RETURN_IF_ERROR(CheckLooksLikeText(data_, path_));
    return ErrorAt(0, "not a VTK XML file (no <VTKFile> tag at the start)");
  }
  auto attr = [](const Tag& t, const char* k) {
    auto it = t.attrs.find(k);
    return it == t.attrs.end() ? std::string() : it->second;
  };
  if (attr(root, "type") != "UnstructuredGrid")
    return ErrorAt(root.begin, absl::StrCat("VTKFile type '", attr(root, "type").substr(0, 40),
                                            "': only UnstructuredGrid is supported"));
  big_endian_ = attr(root, "byte_order") == "BigEndian";
  const std::string ht = attr(root, "header_type");
  if (ht.empty() || ht == "UInt32") header_size_ = 4;
  else if (ht == "UInt64") header_size_ = 8;
  else return ErrorAt(root.begin, absl::StrCat("header_type '", ht.substr(0, 40), "' is not supported"));
  const std::string comp = attr(root, "compressor");
  if (comp == "vtkZLibDataCompressor") compressed_ = true;
  else if (!comp.empty())
    return ErrorAt(root.begin, absl::StrCat("compressor '", comp.substr(0, 40), "' is not supported (only zlib)"));
  // Structure is everything before <AppendedData>, so raw appended bytes are never scanned.
  structure_end_ = data_.size();
  Tag app;
  TF_RETURN_IF_ERROR(FindTag("AppendedData", root.end, data_.size(), &app, &found));
  if (found) {
    structure_end_ = app.begin;
    have_appended_ = true;
    appended_base64_ = attr(app, "encoding") == "base64";
    const size_t us = data_.find('_', app.end);
    if (us == absl::string_view::npos) return ErrorAt(app.begin, "no '_' at the start of <AppendedData>");
    appended_start_ = us + 1;
  }
  Tag piece;
  TF_RETURN_IF_ERROR(FindTag("Piece", root.end, structure_end_, &piece, &found));
  if (!found) return ErrorAt(root.begin, "no <Piece>");
  Tag extra;
  TF_RETURN_IF_ERROR(FindTag("Piece", piece.end, structure_end_, &extra, &found));
  if (found) return ErrorAt(extra.begin, "several <Piece> elements are not supported");
  int64_t np = -1, nc = -1;
  if (!absl::SimpleAtoi(attr(piece, "NumberOfPoints"), &np) || np < 0)
    return ErrorAt(piece.begin, "bad or missing NumberOfPoints");
  if (!absl::SimpleAtoi(attr(piece, "NumberOfCells"), &nc) || nc < 0)
    return ErrorAt(piece.begin, "bad or missing NumberOfCells");
  if (static_cast<uint64_t>(np) > data_.size() || static_cast<uint64_t>(nc) > data_.size())
    return ErrorAt(piece.begin, absl::StrCat("NumberOfPoints ", np, " / NumberOfCells ", nc,
                                             " cannot fit in a file of ", data_.size(), " bytes"));
  // Section ranges.
  auto section = [&](const char* name, size_t* b, size_t* e) -> absl::Status {
    Tag t;
    bool f;
    TF_RETURN_IF_ERROR(FindTag(name, piece.end, structure_end_, &t, &f));
    *b = *e = 0;
    if (!f || t.self_closing) return absl::OkStatus();
    const size_t close = data_.find(absl::StrCat("</", name, ">"), t.end);
    if (close == absl::string_view::npos || close > structure_end_)
      return ErrorAt(t.begin, absl::StrCat("<", name, "> is not closed (truncated file?)"));
    *b = t.end;
    *e = close;
    return absl::OkStatus();
  };
  // Every DataArray of a section: tag and content end.
  auto arrays = [&](size_t b, size_t e, std::vector<std::pair<Tag, size_t>>* out) -> absl::Status {
    size_t p = b;
    for (;;) {
      Tag t;
      bool f;
      TF_RETURN_IF_ERROR(FindTag("DataArray", p, e, &t, &f));
      if (!f) return absl::OkStatus();
      size_t ce = t.end;
      if (!t.self_closing) {
        ce = data_.find("</DataArray>", t.end);
        if (ce == absl::string_view::npos || ce > e)
          return ErrorAt(t.begin, "<DataArray> is not closed (truncated file?)");
        p = ce + 12;
      } else {
        p = t.end;
      }
      out->push_back({t, ce});
    }
  };
  size_t pb, pe, cb, ce, db, de;
  TF_RETURN_IF_ERROR(section("Points", &pb, &pe));
  TF_RETURN_IF_ERROR(section("Cells", &cb, &ce));
  TF_RETURN_IF_ERROR(section("CellData", &db, &de));
  if (pe == 0) return ErrorAt(piece.begin, "no <Points>");
  if (ce == 0) return ErrorAt(piece.begin, "no <Cells>");
  std::vector<std::pair<Tag, size_t>> pa, ca, da;
  TF_RETURN_IF_ERROR(arrays(pb, pe, &pa));
  TF_RETURN_IF_ERROR(arrays(cb, ce, &ca));
  if (de) TF_RETURN_IF_ERROR(arrays(db, de, &da));
  if (pa.empty()) return ErrorAt(pb, "<Points> has no DataArray");
  if (have_appended_) {
    size_t qb, qe;
    std::vector<std::pair<Tag, size_t>> qa;
    TF_RETURN_IF_ERROR(section("PointData", &qb, &qe));
    if (qe) TF_RETURN_IF_ERROR(arrays(qb, qe, &qa));
    for (const auto* v : {&pa, &ca, &da, &qa})
      for (const auto& [t, end] : *v) {
        uint64_t off;
        if (attr(t, "format") == "appended" && absl::SimpleAtoi(attr(t, "offset"), &off))
          appended_offsets_.push_back(off);
      }
    std::sort(appended_offsets_.begin(), appended_offsets_.end());
  }
  std::vector<double> xyz;
  TF_RETURN_IF_ERROR(Decode(pa[0].first, pa[0].second, &xyz));
  if (xyz.size() != static_cast<size_t>(3 * np))
    return ErrorAt(pa[0].first.begin, absl::StrCat("the points array holds ", xyz.size(),
                                                   " values, not 3 x ", np));
  out_->mesh.points.resize(np);
  for (int64_t i = 0; i < np; ++i) out_->mesh.points[i] = Vec3(xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2]);
  std::vector<double>().swap(xyz);
  VtkCells cells;
  bool have_conn = false, have_off = false, have_types = false;
  std::vector<uint64_t> conn_where;
  bool conn_ascii = false;
  size_t conn_pos = 0;
  for (const auto& [t, end] : ca) {
    const std::string name = attr(t, "Name");
    if (name == "connectivity") {
      const std::string f = attr(t, "format");
      conn_ascii = f.empty() || f == "ascii";
      conn_pos = t.begin;
      TF_RETURN_IF_ERROR(Decode(t, end, &cells.connectivity, conn_ascii ? &conn_where : nullptr));
      have_conn = true;
    } else if (name == "offsets") {
      TF_RETURN_IF_ERROR(Decode(t, end, &cells.offsets));
      have_off = true;
    } else if (name == "types") {
      TF_RETURN_IF_ERROR(Decode(t, end, &cells.types));
      have_types = true;
    }
  }
  if (!have_conn || !have_off || !have_types)
    return ErrorAt(cb, "<Cells> needs the connectivity, offsets and types arrays");
  if (cells.types.size() != static_cast<size_t>(nc))
    return ErrorAt(cb, absl::StrCat("the types array holds ", cells.types.size(), " values, not ", nc));
  std::vector<std::string> names;
  for (const auto& [t, end] : da) names.push_back(attr(t, "Name"));
  const int pick = PickLabelArray(names);
  if (pick >= 0) {
    TF_RETURN_IF_ERROR(Decode(da[pick].first, da[pick].second, &cells.labels));
    cells.label_name = names[pick];
  }
  for (size_t i = 0; i < names.size(); ++i)
    if (static_cast<int>(i) != pick) out_->ignored.push_back(absl::StrCat("cell array '", names[i], "' ignored"));
  // Where each cell is: its first connectivity value's line (ascii) or its array's offset.
  out_->where_is_byte = false;
  if (conn_ascii) {
    out_->tet_where.resize(cells.offsets.size());
    for (size_t i = 0; i < cells.offsets.size(); ++i) {
      const int64_t s = i == 0 ? 0 : cells.offsets[i - 1];
      out_->tet_where[i] =
          (s >= 0 && s < static_cast<int64_t>(conn_where.size())) ? conn_where[s] : 0;
    }
  } else {
    // Binary arrays: every cell is named by the line of the connectivity array.
    out_->tet_where.assign(cells.offsets.size(), LineOf(conn_pos));
  }
  return AssembleVtkCells(
      cells,
      [&](size_t cell, const std::string& what) {
        const uint64_t w = cell < out_->tet_where.size() ? out_->tet_where[cell] : 0;
        return absl::InvalidArgumentError(absl::StrCat(path_, ":", w, ": ", what));
      },
      out_);
}

// Binary encodings of one array: base64 of [UInt64 byte count][data], or zlib blocks.
void AppendBinaryArray(std::string* o, const std::string& raw, bool compress) {
  if (!compress) {
    std::string b;
    b.reserve(raw.size() + 8);
    AppendRaw<uint64_t>(&b, raw.size());
    b += raw;
    *o += absl::Base64Escape(b);
    return;
  }
  constexpr size_t kBlock = 1 << 15;
  const size_t nb = (raw.size() + kBlock - 1) / kBlock;
  std::string header, data;
  AppendRaw<uint64_t>(&header, nb);
  AppendRaw<uint64_t>(&header, kBlock);
  AppendRaw<uint64_t>(&header, raw.size() % kBlock);
  std::string buf(compressBound(kBlock), '\0');
  for (size_t i = 0; i < nb; ++i) {
    const size_t n = std::min(kBlock, raw.size() - i * kBlock);
    uLongf dest = buf.size();
    compress2(reinterpret_cast<Bytef*>(buf.data()), &dest,
              reinterpret_cast<const Bytef*>(raw.data() + i * kBlock), n, 6);
    AppendRaw<uint64_t>(&header, dest);
    data.append(buf.data(), dest);
  }
  *o += absl::Base64Escape(header);
  *o += absl::Base64Escape(data);
}

}  // namespace

absl::Status ParseVtu(absl::string_view data, const std::string& path, ParsedMesh* out,
                      DecodeBudget* budget) {
  VtuReader r(data, path, out, budget);
  return r.Run();
}

absl::StatusOr<std::string> WriteVtu(const SegmentedMesh& m, bool binary, bool compress) {
  const size_t nc = m.tets.size() + m.triangles.size();
  std::string o;
  o.reserve(m.points.size() * 64 + m.tets.size() * 64 + 1024);
  o += "<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" "
       "byte_order=\"LittleEndian\" header_type=\"UInt64\"";
  if (binary && compress) o += " compressor=\"vtkZLibDataCompressor\"";
  o += ">\n  <UnstructuredGrid>\n    <Piece NumberOfPoints=\"";
  AppendInt(&o, static_cast<int64_t>(m.points.size()));
  o += "\" NumberOfCells=\"";
  AppendInt(&o, static_cast<int64_t>(nc));
  o += "\">\n";
  const char* fmt = binary ? "binary" : "ascii";
  auto open = [&](const char* type, const char* name, int comps) {
    absl::StrAppend(&o, "        <DataArray type=\"", type, "\" Name=\"", name, "\"");
    if (comps > 1) absl::StrAppend(&o, " NumberOfComponents=\"", comps, "\"");
    absl::StrAppend(&o, " format=\"", fmt, "\">\n");
  };
  auto close = [&]() { o += binary ? "\n        </DataArray>\n" : "        </DataArray>\n"; };
  // Points.
  o += "      <Points>\n";
  open("Float64", "Points", 3);
  if (binary) {
    std::string raw;
    raw.reserve(m.points.size() * 24);
    for (const Vec3& p : m.points)
      for (int k = 0; k < 3; ++k) AppendRaw<double>(&raw, p[k]);
    o += "          ";
    AppendBinaryArray(&o, raw, compress);
  } else {
    for (const Vec3& p : m.points) {
      o += "          ";
      AppendDouble(&o, p.x());
      o += ' ';
      AppendDouble(&o, p.y());
      o += ' ';
      AppendDouble(&o, p.z());
      o += '\n';
    }
  }
  close();
  o += "      </Points>\n      <Cells>\n";
  // Connectivity: tets, then triangles.
  open("Int64", "connectivity", 1);
  if (binary) {
    std::string raw;
    raw.reserve(m.tets.size() * 32 + m.triangles.size() * 24);
    for (const Tet& t : m.tets)
      for (int32_t v : t) AppendRaw<int64_t>(&raw, v);
    for (const Tri& t : m.triangles)
      for (int32_t v : t) AppendRaw<int64_t>(&raw, v);
    o += "          ";
    AppendBinaryArray(&o, raw, compress);
  } else {
    auto line = [&](const int32_t* v, int k) {
      o += "          ";
      for (int j = 0; j < k; ++j) {
        if (j) o += ' ';
        AppendInt(&o, v[j]);
      }
      o += '\n';
    };
    for (const Tet& t : m.tets) line(t.data(), 4);
    for (const Tri& t : m.triangles) line(t.data(), 3);
  }
  close();
  open("Int64", "offsets", 1);
  {
    std::string raw;
    int64_t off = 0;
    for (size_t i = 0; i < nc; ++i) {
      off += i < m.tets.size() ? 4 : 3;
      if (binary) {
        AppendRaw<int64_t>(&raw, off);
      } else {
        o += (i % 16 == 0) ? "          " : " ";
        AppendInt(&o, off);
        if (i % 16 == 15 || i + 1 == nc) o += '\n';
      }
    }
    if (binary) {
      o += "          ";
      AppendBinaryArray(&o, raw, compress);
    }
  }
  close();
  open("UInt8", "types", 1);
  {
    std::string raw;
    for (size_t i = 0; i < nc; ++i) {
      const int type = i < m.tets.size() ? kVtkTet : kVtkTriangle;
      if (binary) {
        raw += static_cast<char>(type);
      } else {
        o += (i % 32 == 0) ? "          " : " ";
        AppendInt(&o, type);
        if (i % 32 == 31 || i + 1 == nc) o += '\n';
      }
    }
    if (binary) {
      o += "          ";
      AppendBinaryArray(&o, raw, compress);
    }
  }
  close();
  o += "      </Cells>\n      <CellData Scalars=\"label\">\n";
  open("Int32", "label", 1);
  {
    std::string raw;
    for (size_t i = 0; i < nc; ++i) {
      const int32_t l = i < m.tets.size() ? m.labels[i] : m.triangle_labels[i - m.tets.size()];
      if (binary) {
        AppendRaw<int32_t>(&raw, l);
      } else {
        o += (i % 16 == 0) ? "          " : " ";
        AppendInt(&o, l);
        if (i % 16 == 15 || i + 1 == nc) o += '\n';
      }
    }
    if (binary) {
      o += "          ";
      AppendBinaryArray(&o, raw, compress);
    }
  }
  close();
  o += "      </CellData>\n    </Piece>\n  </UnstructuredGrid>\n</VTKFile>\n";
  return o;
}

}  // namespace tetflow::io
