#include "geometry/mesh_topology.hpp"

#include <algorithm>
#include <array>
#include <numeric>
#include <string>

#include "core/error.hpp"
#include "geometry/flat_hash.hpp"

namespace e3d {
namespace {

using detail::FlatHash;

void check(const Mesh& mesh, const Weld& weld, const char* what) {
  if (weld.id.size() != mesh.positions.size()) {
    throw InputError(std::string(what) + ": the weld has " + std::to_string(weld.id.size()) +
                     " entries for " + std::to_string(mesh.positions.size()) +
                     " positions (a weld of another mesh?)");
  }
  const auto p = static_cast<int>(mesh.positions.size());
  for (const auto& f : mesh.faces) {
    if ((f.array() < 0).any() || (f.array() >= p).any()) {
      throw InputError(std::string(what) + ": a face index is out of range");
    }
  }
}

}  // namespace

EdgeCensus edge_census(const Mesh& mesh, const Weld& weld) {
  check(mesh, weld, "edge_census");
  std::vector<std::uint64_t> keys;
  keys.reserve(3 * mesh.faces.size());
  for (const auto& f : mesh.faces) {
    for (int k = 0; k < 3; ++k) {
      const int a = weld.id[static_cast<std::size_t>(f[k])];
      const int b = weld.id[static_cast<std::size_t>(f[(k + 1) % 3])];
      if (a != b) keys.push_back(FlatHash::pair_key(a, b));
    }
  }
  std::sort(keys.begin(), keys.end());
  EdgeCensus census;
  for (std::size_t s = 0; s < keys.size();) {
    std::size_t e = s;
    while (e < keys.size() && keys[e] == keys[s]) ++e;
    const std::size_t count = e - s;
    (count == 1 ? census.boundary : count == 2 ? census.manifold : census.non_manifold) += 1;
    s = e;
  }
  return census;
}

std::vector<std::uint8_t> locked_vertices(const Mesh& mesh, const Weld& weld,
                                          std::span<const int> vertices) {
  check(mesh, weld, "locked_vertices");
  const auto nv = static_cast<std::size_t>(weld.count);
  std::vector<std::uint8_t> listed(nv, 0), locked(nv, 0);
  for (const int v : vertices) {
    if (v < 0 || static_cast<std::size_t>(v) >= nv) {
      throw InputError("locked_vertices: welded vertex " + std::to_string(v) + " out of range");
    }
    listed[static_cast<std::size_t>(v)] = 1;
  }
  // Faces around listed vertices, as welded corner triples.
  std::vector<std::array<int, 3>> around;
  for (const auto& f : mesh.faces) {
    const std::array<int, 3> w = {weld.id[static_cast<std::size_t>(f[0])],
                                  weld.id[static_cast<std::size_t>(f[1])],
                                  weld.id[static_cast<std::size_t>(f[2])]};
    if (listed[static_cast<std::size_t>(w[0])] || listed[static_cast<std::size_t>(w[1])] ||
        listed[static_cast<std::size_t>(w[2])]) {
      around.push_back(w);
    }
  }
  // Edge counts: every face using an edge of a listed vertex uses that vertex, so `around` sees
  // all of them.
  std::vector<std::uint64_t> keys;
  keys.reserve(3 * around.size());
  for (const auto& w : around) {
    if (w[0] == w[1] || w[1] == w[2] || w[2] == w[0]) {
      // A face that welds to a segment or a point: whatever it touches is not a clean fan.
      for (const int v : w) locked[static_cast<std::size_t>(v)] = 1;
      continue;
    }
    for (int k = 0; k < 3; ++k) {
      keys.push_back(FlatHash::pair_key(w[static_cast<std::size_t>(k)],
                                        w[static_cast<std::size_t>((k + 1) % 3)]));
    }
  }
  std::sort(keys.begin(), keys.end());
  for (std::size_t s = 0; s < keys.size();) {
    std::size_t e = s;
    while (e < keys.size() && keys[e] == keys[s]) ++e;
    if (e - s != 2) {
      locked[static_cast<std::size_t>(keys[s] >> 32)] = 1;
      locked[static_cast<std::size_t>(keys[s] & 0xffffffffULL)] = 1;
    }
    s = e;
  }
  // Fans: with every edge at v used twice, the link of v (the opposite edge of each face around
  // v) is a union of cycles; v is manifold when it is a single cycle.
  std::vector<int> offset(nv + 1, 0);
  for (const auto& w : around) {
    for (const int v : w) {
      if (listed[static_cast<std::size_t>(v)]) ++offset[static_cast<std::size_t>(v) + 1];
    }
  }
  std::partial_sum(offset.begin(), offset.end(), offset.begin());
  std::vector<std::array<int, 2>> link(static_cast<std::size_t>(offset[nv]));
  std::vector<int> fill(offset.begin(), offset.end() - 1);
  for (const auto& w : around) {
    for (int k = 0; k < 3; ++k) {
      const auto v = static_cast<std::size_t>(w[static_cast<std::size_t>(k)]);
      if (!listed[v]) continue;
      link[static_cast<std::size_t>(fill[v]++)] = {w[static_cast<std::size_t>((k + 1) % 3)],
                                                   w[static_cast<std::size_t>((k + 2) % 3)]};
    }
  }
  std::vector<std::uint8_t> used;
  for (std::size_t v = 0; v < nv; ++v) {
    if (!listed[v] || locked[v]) continue;
    const auto b = static_cast<std::size_t>(offset[v]);
    const auto e = static_cast<std::size_t>(offset[v + 1]);
    if (e == b) continue;  // an isolated vertex: no face moves with it
    used.assign(e - b, 0);
    // Walk the cycle from the first link edge; each link vertex meets exactly two link edges.
    used[0] = 1;
    std::size_t walked = 1;
    int at = link[b][1];
    const int start = link[b][0];
    while (at != start) {
      std::size_t next = e;
      for (std::size_t j = b; j < e; ++j) {
        if (!used[j - b] && (link[j][0] == at || link[j][1] == at)) {
          next = j;
          break;
        }
      }
      if (next == e) break;
      used[next - b] = 1;
      ++walked;
      at = link[next][0] == at ? link[next][1] : link[next][0];
    }
    if (walked != e - b) locked[v] = 1;
  }
  for (std::size_t v = 0; v < nv; ++v) locked[v] = listed[v] ? locked[v] : 0;
  return locked;
}

}  // namespace e3d
