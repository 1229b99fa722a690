#include "report/embed.hpp"

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <map>
#include <memory>
#include <string>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.hpp"
#include "core/image_io.hpp"
#include "io/mesh_io.hpp"
#include "pipeline/run_directory.hpp"
#include "pipeline/run_state.hpp"
#include "render/gbuffer.hpp"

namespace e3d::report {
namespace {

namespace fs = std::filesystem;

void write_text(const fs::path& path, const std::string& text) {
  write_file_atomically(path, std::span<const char>(text.data(), text.size()));
}

void copy_into(const fs::path& from, const fs::path& to) {
  std::error_code ec;
  fs::create_directories(to.parent_path(), ec);
  fs::copy_file(from, to, fs::copy_options::overwrite_existing, ec);
  if (ec) {
    throw IoError("report: cannot copy '" + from.string() + "' to '" + to.string() +
                  "': " + ec.message());
  }
}

// Textures above `max_side` a side shrunk with an area filter (shared Images stay shared).
void shrink_textures(Mesh& mesh, int max_side) {
  std::map<const Image*, std::shared_ptr<const Image>> done;
  for (Material& m : mesh.materials) {
    const std::shared_ptr<const Image>& t = m.base_color_texture;
    if (!t || std::max(t->width(), t->height()) <= max_side) continue;
    auto [it, added] = done.try_emplace(t.get());
    if (added) {
      const double s = static_cast<double>(max_side) / std::max(t->width(), t->height());
      const int w = std::max(1, static_cast<int>(t->width() * s + 0.5));
      const int h = std::max(1, static_cast<int>(t->height() * s + 0.5));
      cv::Mat small;
      cv::resize(to_mat(*t), small, cv::Size(w, h), 0, 0, cv::INTER_AREA);
      it->second = std::make_shared<const Image>(from_mat(small));
    }
    m.base_color_texture = it->second;
  }
}

std::string view_title(const RefineViewRecord& r) {
  return fmt::format("view {} · {} · yaw {:.0f} pitch {:.0f}", r.order + 1,
                     r.source == "main" ? "main schedule" : "greedy", r.angles.yaw_deg,
                     r.angles.pitch_deg);
}

std::string view_note(const RefineViewRecord& r) {
  std::string s = fmt::format("{} · score {:.3f}", to_string(r.type), r.score);
  if (r.type == RefineType::kSkip) return s + " · skipped (nothing left to refine here)";
  double total = 0.0;
  std::string stages;
  for (const auto& [name, t] : r.seconds) {
    total += t;
    stages += fmt::format(" {} {:.1f}", name, t);
  }
  s += fmt::format(" · {:.1f} s ({} )", total, stages.empty() ? "" : stages.substr(1));
  if (r.mesh_faces > 0) s += fmt::format(" · mesh {} faces after it", r.mesh_faces);
  return s;
}

}  // namespace

std::string base64(std::string_view bytes) {
  static constexpr char kAlphabet[] =
      "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((bytes.size() + 2) / 3 * 4);
  std::size_t i = 0;
  const auto byte = [&](std::size_t k) { return static_cast<unsigned char>(bytes[k]); };
  for (; i + 2 < bytes.size(); i += 3) {
    const unsigned v = (byte(i) << 16) | (byte(i + 1) << 8) | byte(i + 2);
    out += kAlphabet[(v >> 18) & 63];
    out += kAlphabet[(v >> 12) & 63];
    out += kAlphabet[(v >> 6) & 63];
    out += kAlphabet[v & 63];
  }
  if (i + 1 == bytes.size()) {
    const unsigned v = byte(i) << 16;
    out += kAlphabet[(v >> 18) & 63];
    out += kAlphabet[(v >> 12) & 63];
    out += "==";
  } else if (i + 2 == bytes.size()) {
    const unsigned v = (byte(i) << 16) | (byte(i + 1) << 8);
    out += kAlphabet[(v >> 18) & 63];
    out += kAlphabet[(v >> 12) & 63];
    out += kAlphabet[(v >> 6) & 63];
    out += '=';
  }
  return out;
}

ModelScript write_model_script(const fs::path& model, const fs::path& script,
                               const std::string& key, int max_texture) {
  Mesh mesh;
  try {
    mesh = read_mesh(model);
  } catch (const InputError& e) {
    throw InputError("report: cannot load the model '" + model.string() + "': " + e.what());
  }
  ModelScript info;
  info.bounds = bounding_box(mesh);
  info.faces = static_cast<std::int64_t>(mesh.faces.size());
  shrink_textures(mesh, max_texture);
  std::error_code ec;
  fs::create_directories(script.parent_path(), ec);
  const fs::path glb = script.parent_path() / (script.stem().string() + ".glb");
  write_mesh(glb, mesh);
  const std::string bytes = read_file(glb);
  fs::remove(glb, ec);
  info.glb_bytes = bytes.size();
  // One assignment per file; the page's <script> tags run them in order before viewer.js.
  write_text(script, "(window.E3D_MODELS = window.E3D_MODELS || {})[" + nlohmann::json(key).dump() +
                         "] =\n\"" + base64(bytes) + "\";\n");
  return info;
}

std::vector<ViewStrip> write_view_strips(const fs::path& run_dir, const fs::path& page_dir) {
  const RunDirectory run(run_dir);
  std::error_code ec;
  if (!fs::is_regular_file(run.checkpoint(), ec)) return {};
  const RunCheckpoint checkpoint = run.read_checkpoint("report").value_or(RunCheckpoint());
  struct Stage {
    fs::path (ViewFolder::*file)() const;
    const char* label;
  };
  static constexpr Stage kStages[] = {{&ViewFolder::render, "render"},
                                      {&ViewFolder::refined, "refined image"},
                                      {&ViewFolder::normals_pred, "predicted normals"},
                                      {&ViewFolder::mask, "refinement mask"},
                                      {&ViewFolder::filter_mask, "filter mask"}};
  std::vector<ViewStrip> strips;
  for (const CheckpointView& v : checkpoint.views) {
    const RefineViewRecord& r = v.record;
    ViewStrip strip{view_title(r), view_note(r), {}};
    if (!r.folder.empty()) {
      const ViewFolder from = run.view(r.folder);
      // The page keeps the view folders' file names, below views/.
      const fs::path rel = fs::path("views") / r.folder;
      for (const Stage& s : kStages) {
        StripImage im{s.label, ""};
        const fs::path file = (from.*s.file)();
        if (fs::is_regular_file(file, ec)) {
          copy_into(file, page_dir / rel / file.filename());
          im.src = (rel / file.filename()).generic_string();
        }
        strip.images.push_back(im);
      }
      // The fused mesh after this view, as its normals from the view's camera.
      StripImage fused{"fused mesh (normals)", ""};
      if (fs::is_regular_file(from.mesh(), ec)) {
        const Mesh mesh = read_mesh(from.mesh());
        const GBuffer g = render_gbuffer(mesh, v.camera);
        fs::create_directories(page_dir / rel, ec);
        write_image(page_dir / rel / "fused.png", normal_to_color(g));
        fused.src = (rel / "fused.png").generic_string();
      }
      strip.images.push_back(fused);
    }
    strips.push_back(std::move(strip));
  }
  return strips;
}

}  // namespace e3d::report
