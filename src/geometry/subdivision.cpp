#include "geometry/subdivision.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <numeric>
#include <string>

#include "core/error.hpp"
#include "geometry/flat_hash.hpp"

namespace e3d {
namespace {

using detail::FlatHash;

// One face corner: indices into positions, uvs and normals (−1 where the mesh has none).
struct Corner {
  int p = -1;
  int t = -1;
  int n = -1;
};

// A welded edge that is too long.
struct EdgeRecord {
  std::uint64_t key = 0;
  double length2 = 0.0;   // projected, squared pixels
  std::int64_t uses = 0;  // faces that contain it (each adds one face when it splits)
  int new_vertex = -1;    // welded id of its midpoint, made on first use
  Eigen::Vector3f position = Eigen::Vector3f::Zero();  // of the midpoint, once made
  bool split = true;
};

// A face that has at least one edge in the table, with the record of each of its edges (or −1).
struct Touched {
  int face = 0;
  std::array<int, 3> record{-1, -1, -1};
};

class Subdivider {
 public:
  Subdivider(SubdivisionResult& out, const Camera& camera, const Image& active,
             std::span<const std::uint8_t> selected, std::span<const Eigen::Vector3f> normals,
             const SubdivisionOptions& options)
      : out_(out),
        m_(out.mesh),
        camera_(camera),
        rotation_(view_rotation(camera)),
        centre_(camera_position(camera)),
        scale_(1.0 / pixel_size(camera)),
        selected_(selected),
        options_(options),
        normals_w_(normals.begin(), normals.end()) {
    pixel_.reserve(m_.positions.size());
    for (const auto& p : m_.positions) pixel_.push_back(project(p));
    fresh_.resize(m_.faces.size());
    std::iota(fresh_.begin(), fresh_.end(), 0);
    // Summed-area table of the active pixels, for "does this box contain an active pixel".
    const int h = camera.height;
    const int w = camera.width;
    sat_.assign(static_cast<std::size_t>(h + 1) * static_cast<std::size_t>(w + 1), 0);
    for (int y = 0; y < h; ++y) {
      std::int64_t row = 0;
      for (int x = 0; x < w; ++x) {
        row += active.at(y, x) > 0.5f ? 1 : 0;
        sat_[index(y + 1, x + 1)] = sat_[index(y, x + 1)] + row;
      }
    }
  }

  // One round; false when nothing was split.
  bool round() {
    collect_candidates();
    if (records_.empty()) return false;
    touch_faces();
    apply_cap();
    bool any = false;
    next_fresh_.clear();
    for (const Touched& t : touched_) {
      if (split_face(t)) any = true;
    }
    std::sort(next_fresh_.begin(), next_fresh_.end());
    fresh_.swap(next_fresh_);
    if (any) ++out_.rounds;
    return any && !out_.cap_hit;
  }

 private:
  [[nodiscard]] Eigen::Vector2d project(const Eigen::Vector3f& p) const {
    const Eigen::Vector3d v = rotation_ * (p.cast<double>() - centre_);
    return {0.5 * camera_.width + v.x() * scale_, 0.5 * camera_.height - v.y() * scale_};
  }
  [[nodiscard]] std::size_t index(int y, int x) const {
    return static_cast<std::size_t>(y) * static_cast<std::size_t>(camera_.width + 1) +
           static_cast<std::size_t>(x);
  }
  [[nodiscard]] int welded(int p) const { return out_.weld.id[static_cast<std::size_t>(p)]; }

  // Whether the pixel squares under the face's projected bounding box hold an active pixel.
  [[nodiscard]] bool in_scope(std::size_t f) const {
    if (!selected_[static_cast<std::size_t>(out_.face_parent[f])]) return false;
    const Eigen::Vector3i& t = m_.faces[f];
    Eigen::Vector2d lo = pixel_[static_cast<std::size_t>(t[0])];
    Eigen::Vector2d hi = lo;
    for (int k = 1; k < 3; ++k) {
      lo = lo.cwiseMin(pixel_[static_cast<std::size_t>(t[k])]);
      hi = hi.cwiseMax(pixel_[static_cast<std::size_t>(t[k])]);
    }
    const int x0 = std::max(0, static_cast<int>(std::floor(lo.x())));
    const int y0 = std::max(0, static_cast<int>(std::floor(lo.y())));
    const int x1 = std::min(camera_.width - 1, static_cast<int>(std::floor(hi.x())));
    const int y1 = std::min(camera_.height - 1, static_cast<int>(std::floor(hi.y())));
    if (x0 > x1 || y0 > y1) return false;
    const std::int64_t count = sat_[index(y1 + 1, x1 + 1)] - sat_[index(y0, x1 + 1)] -
                               sat_[index(y1 + 1, x0)] + sat_[index(y0, x0)];
    return count > 0;
  }

  void collect_candidates() {
    records_.clear();
    table_ = FlatHash(1024);
    const double max2 = options_.max_edge_pixels * options_.max_edge_pixels;
    for (const int fi : fresh_) {
      const auto f = static_cast<std::size_t>(fi);
      if (!in_scope(f)) continue;
      const Eigen::Vector3i& t = m_.faces[f];
      for (int k = 0; k < 3; ++k) {
        const int a = t[k];
        const int b = t[(k + 1) % 3];
        const int wa = welded(a);
        const int wb = welded(b);
        if (wa == wb) continue;
        const double len2 =
            (pixel_[static_cast<std::size_t>(a)] - pixel_[static_cast<std::size_t>(b)])
                .squaredNorm();
        if (!(len2 > max2)) continue;
        bool inserted = false;
        table_.insert(FlatHash::pair_key(wa, wb), static_cast<int>(records_.size()), &inserted);
        if (inserted) records_.push_back({FlatHash::pair_key(wa, wb), len2});
      }
    }
  }

  // Every face (in scope or not) with an edge in the table, in face order. Only the faces made in
  // the last round can have one: every in-scope edge that was too long was split, an edge of a new
  // face is shared with new faces only unless it is an unsplit edge of its parent, and such an edge
  // was short or had no face in scope on either side (scope is inherited by children).
  void touch_faces() {
    touched_.clear();
    std::vector<std::uint8_t> flagged(static_cast<std::size_t>(out_.weld.count), 0);
    for (const EdgeRecord& r : records_) {
      flagged[static_cast<std::size_t>(r.key >> 32)] = 1;
      flagged[static_cast<std::size_t>(r.key & 0xffffffffULL)] = 1;
    }
    for (const int fi : fresh_) {
      const auto f = static_cast<std::size_t>(fi);
      const Eigen::Vector3i& t = m_.faces[f];
      const int w[3] = {welded(t[0]), welded(t[1]), welded(t[2])};
      const int marks = flagged[static_cast<std::size_t>(w[0])] +
                        flagged[static_cast<std::size_t>(w[1])] +
                        flagged[static_cast<std::size_t>(w[2])];
      if (marks < 2) continue;
      Touched touched{static_cast<int>(f)};
      bool any = false;
      for (int k = 0; k < 3; ++k) {
        if (w[k] == w[(k + 1) % 3]) continue;
        const int r = table_.find(FlatHash::pair_key(w[k], w[(k + 1) % 3]));
        if (r < 0) continue;
        touched.record[static_cast<std::size_t>(k)] = r;
        ++records_[static_cast<std::size_t>(r)].uses;
        any = true;
      }
      if (any) touched_.push_back(touched);
    }
  }

  // Under the cap, only the longest edges whose added faces fit are split (ties by key, so the
  // choice does not depend on the order edges were met in).
  void apply_cap() {
    std::int64_t added = 0;
    for (const EdgeRecord& r : records_) added += r.uses;
    const auto faces = static_cast<std::int64_t>(m_.faces.size());
    if (faces + added <= options_.max_faces) return;
    out_.cap_hit = true;
    std::vector<int> order(records_.size());
    std::iota(order.begin(), order.end(), 0);
    std::sort(order.begin(), order.end(), [&](int a, int b) {
      const EdgeRecord& ra = records_[static_cast<std::size_t>(a)];
      const EdgeRecord& rb = records_[static_cast<std::size_t>(b)];
      return ra.length2 != rb.length2 ? ra.length2 > rb.length2 : ra.key < rb.key;
    });
    std::int64_t room = options_.max_faces - faces;
    for (const int i : order) {
      EdgeRecord& r = records_[static_cast<std::size_t>(i)];
      r.split = r.uses <= room;
      if (r.split) room -= r.uses;
    }
  }

  // The midpoint corner of the edge c → d whose welded record is `rec`.
  // The midpoint's coordinates and welded normal, once per welded edge, so that every position
  // index pair on that edge (duplicates along a seam) gets the same bits. Computed from the
  // endpoints in welded-id order.
  void place(const Corner& c, const Corner& d, EdgeRecord& rec) {
    rec.new_vertex = out_.weld.count++;
    const bool c_first = welded(c.p) < welded(d.p);
    const int a = c_first ? c.p : d.p;
    const int b = c_first ? d.p : c.p;
    const Eigen::Vector3f pa = m_.positions[static_cast<std::size_t>(a)];
    const Eigen::Vector3f pb = m_.positions[static_cast<std::size_t>(b)];
    const Eigen::Vector3f mid = 0.5f * (pa + pb);
    rec.position = mid;
    if (normals_w_.empty()) return;
    const Eigen::Vector3f na = normals_w_[static_cast<std::size_t>(welded(a))];
    const Eigen::Vector3f nb = normals_w_[static_cast<std::size_t>(welded(b))];
    const bool smooth = na != Eigen::Vector3f::Zero() && nb != Eigen::Vector3f::Zero();
    if (smooth && options_.phong_shape != 0.0) {
      // Phong tessellation: the mean of the midpoint's projections onto the endpoints' tangent
      // planes, blended with the flat midpoint by the shape factor.
      const Eigen::Vector3d m = mid.cast<double>();
      const Eigen::Vector3d da = na.cast<double>();
      const Eigen::Vector3d db = nb.cast<double>();
      const Eigen::Vector3d on_a = m - (m - pa.cast<double>()).dot(da) * da;
      const Eigen::Vector3d on_b = m - (m - pb.cast<double>()).dot(db) * db;
      const double alpha = options_.phong_shape;
      rec.position = ((1.0 - alpha) * m + alpha * 0.5 * (on_a + on_b)).cast<float>();
    }
    const Eigen::Vector3f sum = na + nb;
    normals_w_.push_back(smooth && sum.norm() > 1e-12f ? Eigen::Vector3f(sum.normalized())
                                                       : Eigen::Vector3f::Zero());
  }

  Corner midpoint(const Corner& c, const Corner& d, EdgeRecord& rec) {
    if (rec.new_vertex < 0) place(c, d, rec);
    Corner m;
    bool inserted = false;
    m.p = positions_.insert(FlatHash::pair_key(c.p, d.p), static_cast<int>(m_.positions.size()),
                            &inserted);
    if (inserted) {
      const Eigen::Vector3f p = rec.position;
      m_.positions.push_back(p);
      pixel_.push_back(project(p));
      out_.weld.id.push_back(rec.new_vertex);
      out_.position_parents.emplace_back(c.p, d.p);
      if (m_.has_colors()) {
        const Eigen::Vector3f col = 0.5f * (m_.colors[static_cast<std::size_t>(c.p)] +
                                            m_.colors[static_cast<std::size_t>(d.p)]);
        m_.colors.push_back(col);
      }
    }
    if (c.t >= 0) {
      m.t = uvs_.insert(FlatHash::pair_key(c.t, d.t), static_cast<int>(m_.uvs.size()), &inserted);
      if (inserted) {
        const Eigen::Vector2f uv =
            0.5f * (m_.uvs[static_cast<std::size_t>(c.t)] + m_.uvs[static_cast<std::size_t>(d.t)]);
        m_.uvs.push_back(uv);
      }
    }
    if (c.n >= 0) {
      m.n = normals_.insert(FlatHash::pair_key(c.n, d.n), static_cast<int>(m_.normals.size()),
                            &inserted);
      if (inserted) {
        const Eigen::Vector3f a = m_.normals[static_cast<std::size_t>(c.n)];
        const Eigen::Vector3f b = m_.normals[static_cast<std::size_t>(d.n)];
        // Equal normals stay bitwise equal (renormalizing a unit vector can move its last bit),
        // so a smooth group stays one group for displacement's normal update.
        const Eigen::Vector3f sum = a + b;
        const float len = sum.norm();
        m_.normals.push_back(a == b || !(len > 1e-12f) ? a : Eigen::Vector3f(sum / len));
      }
    }
    return m;
  }

  [[nodiscard]] Corner corner(std::size_t f, int k) const {
    Corner c;
    c.p = m_.faces[f][k];
    if (m_.has_uvs()) c.t = m_.uv_faces[f][k];
    if (m_.has_normals()) c.n = m_.normal_faces[f][k];
    return c;
  }

  void emit(std::size_t f, bool first, const Corner& a, const Corner& b, const Corner& c) {
    const Eigen::Vector3i p(a.p, b.p, c.p);
    const Eigen::Vector3i t(a.t, b.t, c.t);
    const Eigen::Vector3i n(a.n, b.n, c.n);
    next_fresh_.push_back(first ? static_cast<int>(f) : static_cast<int>(m_.faces.size()));
    if (first) {
      m_.faces[f] = p;
      if (m_.has_uvs()) m_.uv_faces[f] = t;
      if (m_.has_normals()) m_.normal_faces[f] = n;
      return;
    }
    m_.faces.push_back(p);
    if (m_.has_uvs()) m_.uv_faces.push_back(t);
    if (m_.has_normals()) m_.normal_faces.push_back(n);
    if (!m_.face_materials.empty()) m_.face_materials.push_back(m_.face_materials[f]);
    out_.face_parent.push_back(out_.face_parent[f]);
  }

  [[nodiscard]] double distance2(const Corner& a, const Corner& b) const {
    return (m_.positions[static_cast<std::size_t>(a.p)].cast<double>() -
            m_.positions[static_cast<std::size_t>(b.p)].cast<double>())
        .squaredNorm();
  }

  bool split_face(const Touched& t) {
    const auto f = static_cast<std::size_t>(t.face);
    std::array<bool, 3> split{};
    int count = 0;
    for (std::size_t k = 0; k < 3; ++k) {
      split[k] = t.record[k] >= 0 && records_[static_cast<std::size_t>(t.record[k])].split;
      count += split[k] ? 1 : 0;
    }
    if (count == 0) return false;
    const Corner c[3] = {corner(f, 0), corner(f, 1), corner(f, 2)};
    Corner mid[3];
    for (std::size_t k = 0; k < 3; ++k) {
      if (split[k]) {
        mid[k] = midpoint(c[k], c[(k + 1) % 3], records_[static_cast<std::size_t>(t.record[k])]);
      }
    }
    ++out_.faces_split;
    if (count == 3) {
      emit(f, true, c[0], mid[0], mid[2]);
      emit(f, false, mid[0], c[1], mid[1]);
      emit(f, false, mid[2], mid[1], c[2]);
      emit(f, false, mid[0], mid[1], mid[2]);
      return true;
    }
    if (count == 1) {
      const std::size_t k = split[0] ? 0 : split[1] ? 1 : 2;
      const Corner& a = c[k];
      const Corner& b = c[(k + 1) % 3];
      const Corner& o = c[(k + 2) % 3];
      emit(f, true, a, mid[k], o);
      emit(f, false, mid[k], b, o);
      return true;
    }
    // Two: edge k stays; m1 on (b, o), m2 on (o, a).
    const std::size_t k = !split[0] ? 0 : !split[1] ? 1 : 2;
    const Corner& a = c[k];
    const Corner& b = c[(k + 1) % 3];
    const Corner& o = c[(k + 2) % 3];
    const Corner& m1 = mid[(k + 1) % 3];
    const Corner& m2 = mid[(k + 2) % 3];
    emit(f, true, m1, o, m2);
    if (distance2(a, m1) <= distance2(b, m2)) {
      emit(f, false, a, b, m1);
      emit(f, false, a, m1, m2);
    } else {
      emit(f, false, a, b, m2);
      emit(f, false, b, m1, m2);
    }
    return true;
  }

 public:
  void finish_round() {
    for (const EdgeRecord& r : records_) out_.edges_split += r.split && r.new_vertex >= 0 ? 1 : 0;
    positions_ = FlatHash(1024);
    uvs_ = FlatHash(1024);
    normals_ = FlatHash(1024);
  }

 private:
  SubdivisionResult& out_;
  Mesh& m_;
  const Camera& camera_;
  Eigen::Matrix3d rotation_;
  Eigen::Vector3d centre_;
  double scale_;
  std::span<const std::uint8_t> selected_;
  const SubdivisionOptions& options_;
  std::vector<Eigen::Vector2d> pixel_;  // projected position of every position
  std::vector<std::int64_t> sat_;
  std::vector<EdgeRecord> records_;
  std::vector<Touched> touched_;
  std::vector<int> fresh_;  // faces made or rewritten in the last round (all, at first)
  std::vector<int> next_fresh_;
  FlatHash table_{16};
  FlatHash positions_{1024};
  FlatHash uvs_{1024};
  FlatHash normals_{1024};
  std::vector<Eigen::Vector3f> normals_w_;  // per welded vertex (empty: flat midpoints)
};

}  // namespace

SubdivisionResult subdivide_in_view(const Mesh& mesh, const Weld& weld, const Camera& camera,
                                    const Image& active, std::span<const std::uint8_t> selected,
                                    const SubdivisionOptions& options,
                                    std::span<const Eigen::Vector3f> welded_normals) {
  if (weld.id.size() != mesh.positions.size()) {
    throw InputError("subdivide_in_view: the weld has " + std::to_string(weld.id.size()) +
                     " entries for " + std::to_string(mesh.positions.size()) + " positions");
  }
  if (selected.size() != mesh.faces.size()) {
    throw InputError("subdivide_in_view: the selection has " + std::to_string(selected.size()) +
                     " entries for " + std::to_string(mesh.faces.size()) + " faces");
  }
  if (active.height() != camera.height || active.width() != camera.width ||
      active.channels() != 1) {
    throw InputError("subdivide_in_view: the active mask must be H×W×1 of the camera's size");
  }
  if (!(options.max_edge_pixels > 0.0) || !std::isfinite(options.max_edge_pixels) ||
      options.max_rounds < 0 || options.max_faces < 1 ||
      !(options.phong_shape >= 0.0 && options.phong_shape <= 1.0)) {
    throw InputError(
        "subdivide_in_view: max_edge_pixels must be positive, max_rounds ≥ 0, max_faces ≥ 1, "
        "phong_shape in [0, 1]");
  }
  if (!welded_normals.empty() && welded_normals.size() != static_cast<std::size_t>(weld.count)) {
    throw InputError("subdivide_in_view: " + std::to_string(welded_normals.size()) +
                     " welded normals for " + std::to_string(weld.count) + " welded vertices");
  }
  SubdivisionResult out;
  out.mesh = mesh;
  out.weld = weld;
  out.face_parent.resize(mesh.faces.size());
  std::iota(out.face_parent.begin(), out.face_parent.end(), 0);
  Subdivider s(out, camera, active, selected, welded_normals, options);
  for (int r = 0; r < options.max_rounds; ++r) {
    const bool more = s.round();
    s.finish_round();
    if (!more) break;
  }
  return out;
}

}  // namespace e3d
