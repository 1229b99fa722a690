#pragma once
// Internal to src/geometry (mesh_topology.cpp, subdivision.cpp, displacement.cpp): an
// open-addressing hash map from 64-bit keys to int, for the edge and vertex tables of meshes with
// millions of faces, where std::unordered_map's node allocations dominate. Lookups and insertions
// only; nothing iterates it, so its layout never leaks into a result's order.

#include <cstdint>
#include <vector>

namespace e3d::detail {

class FlatHash {
 public:
  static constexpr std::uint64_t kEmpty = ~std::uint64_t{0};  // reserved: never a key

  explicit FlatHash(std::size_t expected = 16) {
    std::size_t cap = 16;
    while (cap < 2 * expected) cap *= 2;
    keys_.assign(cap, kEmpty);
    values_.assign(cap, -1);
  }

  // The value of `key`, or −1.
  [[nodiscard]] int find(std::uint64_t key) const {
    std::size_t i = slot(key);
    while (keys_[i] != kEmpty) {
      if (keys_[i] == key) return values_[i];
      i = (i + 1) & (keys_.size() - 1);
    }
    return -1;
  }

  // The value of `key`; inserts `value` first when the key is new (then `inserted` is true).
  int insert(std::uint64_t key, int value, bool* inserted = nullptr) {
    if (2 * (size_ + 1) > keys_.size()) grow();
    std::size_t i = slot(key);
    while (keys_[i] != kEmpty) {
      if (keys_[i] == key) {
        if (inserted != nullptr) *inserted = false;
        return values_[i];
      }
      i = (i + 1) & (keys_.size() - 1);
    }
    keys_[i] = key;
    values_[i] = value;
    ++size_;
    if (inserted != nullptr) *inserted = true;
    return value;
  }

  [[nodiscard]] std::size_t size() const { return size_; }

  // The key of an unordered pair of 32-bit indices.
  static std::uint64_t pair_key(int a, int b) {
    const auto lo = static_cast<std::uint32_t>(a < b ? a : b);
    const auto hi = static_cast<std::uint32_t>(a < b ? b : a);
    return (std::uint64_t{lo} << 32) | hi;
  }

 private:
  [[nodiscard]] std::size_t slot(std::uint64_t key) const {
    // splitmix64's finalizer: pair keys are highly structured.
    key ^= key >> 30;
    key *= 0xbf58476d1ce4e5b9ULL;
    key ^= key >> 27;
    key *= 0x94d049bb133111ebULL;
    key ^= key >> 31;
    return static_cast<std::size_t>(key) & (keys_.size() - 1);
  }

  void grow() {
    std::vector<std::uint64_t> old_keys(keys_.size() * 2, kEmpty);
    std::vector<int> old_values(keys_.size() * 2, -1);
    old_keys.swap(keys_);
    old_values.swap(values_);
    size_ = 0;
    for (std::size_t i = 0; i < old_keys.size(); ++i) {
      if (old_keys[i] != kEmpty) insert(old_keys[i], old_values[i]);
    }
  }

  std::vector<std::uint64_t> keys_;
  std::vector<int> values_;
  std::size_t size_ = 0;
};

}  // namespace e3d::detail
