#pragma once
// One page of a report (report/report.hpp): the content as plain values, and its HTML.
// Internal to the report module; paths in these structs are URLs relative to the page.

#include <string>
#include <vector>

#include <Eigen/Core>

namespace e3d::report {

// One of the three viewers. `script` empty: the model is not available, `missing` says why.
struct ViewerSlot {
  std::string key;     // "degraded", "refined", "original": the key in window.E3D_MODELS
  std::string label;   // heading above the viewer
  std::string script;  // models/NAME.js, relative to the page
  std::string source;  // the model file shown (for the caption)
  std::string missing;
};

struct StripImage {
  std::string label;
  std::string src;  // relative to the page; empty: not in the view's folder
};

struct ViewStrip {
  std::string title;               // "view 3 · main 3/12 · yaw 90 pitch 0"
  std::string note;                // type, score, timings
  std::vector<StripImage> images;  // empty for a skipped view
};

struct Page {
  std::string title;
  std::string root;                  // relative URL of the report's root folder: "" or "../../"
  std::string nav_html;              // links above the title (already HTML)
  std::vector<std::string> missing;  // notices shown at the top
  std::vector<ViewerSlot> viewers;   // empty: no viewer section
  Eigen::Vector3f center = Eigen::Vector3f::Zero();  // the frame the cameras look at
  float radius = 1.0f;
  std::vector<ViewStrip> strips;
  bool has_run = false;      // strips come from a run (else the section says there is none)
  std::string metrics_html;  // tables (report/tables.hpp)
  std::string plot_html;     // the RAPSD plot
  std::vector<StripImage> eval_images;  // contact sheet, eval's own rapsd.png
};

// The page as a complete HTML document (inline style; scripts: the models' then viewer.js).
[[nodiscard]] std::string page_html(const Page& page);

// Text escaped for HTML content and attribute values.
[[nodiscard]] std::string escape_html(const std::string& text);

}  // namespace e3d::report
