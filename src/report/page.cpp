#include "report/page.hpp"

#include <string>

#include <fmt/format.h>

namespace e3d::report {
namespace {

constexpr const char* kStyle = R"css(
:root { font-family: system-ui, sans-serif; color: #222; background: #fff; }
body { margin: 0 auto; padding: 1em 2em 4em; max-width: 1600px; }
h1 { font-size: 1.5em; margin: 0.3em 0; }
h2 { font-size: 1.2em; margin: 1.5em 0 0.5em; border-bottom: 1px solid #ddd; }
nav { font-size: 0.9em; color: #555; }
nav a { margin-right: 0.8em; }
.missing { background: #fff4e0; border: 1px solid #e8b050; padding: 0.5em 1em; }
.missing li { margin: 0.2em 0; }
#viewers { display: grid; grid-template-columns: repeat(3, 1fr); gap: 0.8em; }
.viewer { position: relative; height: 420px; border: 1px solid #ccc; background: #f4f4f4; }
.viewer canvas { width: 100%; height: 100%; display: block; cursor: grab; }
.viewer .label { position: absolute; top: 0.3em; left: 0.5em; font-weight: 600; }
.viewer .status { position: absolute; bottom: 0.3em; left: 0.5em; font-size: 0.85em; color: #666; }
.viewer[data-missing] { display: flex; align-items: center; justify-content: center;
  text-align: center; color: #8a5a00; padding: 1em; box-sizing: border-box; }
.caption { font-size: 0.8em; color: #666; word-break: break-all; }
.controls { margin: 0.4em 0; font-size: 0.9em; }
.strip { margin: 1em 0; }
.strip .title { font-weight: 600; }
.strip .note { font-size: 0.85em; color: #555; }
.strip .images { display: flex; gap: 0.4em; overflow-x: auto; }
.strip figure { margin: 0; text-align: center; font-size: 0.8em; color: #555; }
.strip img { width: 200px; height: 200px; object-fit: contain; background: #eee;
  image-rendering: auto; display: block; }
.strip .absent { width: 200px; height: 200px; display: flex; align-items: center;
  justify-content: center; background: #f6f6f6; color: #999; }
.arrow { align-self: center; color: #999; }
table { border-collapse: collapse; font-size: 0.9em; margin: 0.5em 0; }
th, td { border: 1px solid #ddd; padding: 0.25em 0.6em; text-align: right; }
th:first-child, td:first-child, td.name { text-align: left; }
thead th { background: #f2f2f2; }
td.null { color: #aaa; }
.eval-images img { max-width: 100%; border: 1px solid #ddd; margin: 0.3em 0; }
svg text { font-size: 12px; fill: #333; }
)css";

std::string viewer_html(const ViewerSlot& v) {
  std::string s = "<div><div class=\"viewer\" data-model=\"" + escape_html(v.key) +
                  "\" data-label=\"" + escape_html(v.label) + "\"";
  if (v.script.empty()) {
    s += " data-missing=\"" + escape_html(v.missing) + "\"><div>" + escape_html(v.label) +
         ": not available<br><small>" + escape_html(v.missing) + "</small></div></div>";
  } else {
    s += "><span class=\"label\">" + escape_html(v.label) +
         "</span><span class=\"status\">loading…</span></div>";
  }
  if (!v.source.empty()) s += "<div class=\"caption\">" + escape_html(v.source) + "</div>";
  return s + "</div>\n";
}

std::string strip_html(const ViewStrip& strip) {
  std::string s = "<div class=\"strip\"><div class=\"title\">" + escape_html(strip.title) +
                  "</div><div class=\"note\">" + escape_html(strip.note) + "</div>";
  if (!strip.images.empty()) {
    s += "<div class=\"images\">";
    bool first = true;
    for (const StripImage& im : strip.images) {
      if (!first) s += "<span class=\"arrow\">→</span>";
      first = false;
      s += "<figure>";
      if (im.src.empty()) {
        s += "<div class=\"absent\">none</div>";
      } else {
        s += "<a href=\"" + escape_html(im.src) + "\"><img loading=\"lazy\" src=\"" +
             escape_html(im.src) + "\" alt=\"" + escape_html(im.label) + "\"></a>";
      }
      s += "<figcaption>" + escape_html(im.label) + "</figcaption></figure>";
    }
    s += "</div>";
  }
  return s + "</div>\n";
}

}  // namespace

std::string escape_html(const std::string& text) {
  std::string out;
  out.reserve(text.size());
  for (const char c : text) {
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      case '\'':
        out += "&#39;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

std::string page_html(const Page& page) {
  std::string s =
      "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n"
      "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
      "<title>" +
      escape_html(page.title) + "</title>\n<style>" + kStyle +
      "</style></head>\n"
      "<body>\n";
  if (!page.nav_html.empty()) s += "<nav>" + page.nav_html + "</nav>\n";
  s += "<h1>" + escape_html(page.title) + "</h1>\n";
  if (!page.missing.empty()) {
    s += "<div class=\"missing\" id=\"missing\"><strong>Not shown:</strong><ul>";
    for (const std::string& m : page.missing) s += "<li>" + escape_html(m) + "</li>";
    s += "</ul></div>\n";
  }
  if (!page.viewers.empty()) {
    s +=
        "<h2>Models</h2>\n<div class=\"controls\">Drag to orbit, wheel to zoom, right-drag to pan: "
        "the three viewers move together. <label><input type=\"checkbox\" id=\"unlit\"> "
        "texture only (unlit)</label> <button id=\"home\">reset view</button></div>\n";
    s += fmt::format("<div id=\"viewers\" data-center=\"{},{},{}\" data-radius=\"{}\">\n",
                     page.center.x(), page.center.y(), page.center.z(), page.radius);
    for (const ViewerSlot& v : page.viewers) s += viewer_html(v);
    s += "</div>\n";
  }
  if (!page.metrics_html.empty() || !page.plot_html.empty()) {
    s += "<h2>Metrics</h2>\n" + page.metrics_html + page.plot_html;
  }
  if (!page.eval_images.empty()) {
    s += "<div class=\"eval-images\">";
    for (const StripImage& im : page.eval_images) {
      s += "<figure><figcaption>" + escape_html(im.label) + "</figcaption><a href=\"" +
           escape_html(im.src) + "\"><img src=\"" + escape_html(im.src) + "\" alt=\"" +
           escape_html(im.label) + "\"></a></figure>";
    }
    s += "</div>\n";
  }
  if (page.has_run || !page.strips.empty()) {
    s += "<h2>Views of the refinement</h2>\n<div id=\"strips\">\n";
    if (page.strips.empty()) s += "<p>No view has finished yet.</p>\n";
    for (const ViewStrip& strip : page.strips) s += strip_html(strip);
    s += "</div>\n";
  }
  for (const ViewerSlot& v : page.viewers) {
    if (!v.script.empty()) s += "<script src=\"" + escape_html(v.script) + "\"></script>\n";
  }
  if (!page.viewers.empty()) {
    s += "<script src=\"" + escape_html(page.root) + "viewer.js\"></script>\n";
  }
  s += "<footer class=\"caption\">Written by elevate3d report. 3D viewers: three.js (MIT, <a "
       "href=\"" +
       escape_html(page.root) + "THREE_LICENSE.txt\">licence</a>).</footer>\n";
  return s + "</body></html>\n";
}

}  // namespace e3d::report
