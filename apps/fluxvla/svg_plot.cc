#include "svg_plot.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include <fmt/format.h>

namespace fluxvla::app {

namespace {

std::string svg_escape(const std::string& s) {
  std::string o;
  for (char c : s) {
    if (c == '<')
      o += "&lt;";
    else if (c == '>')
      o += "&gt;";
    else if (c == '&')
      o += "&amp;";
    else
      o += c;
  }
  return o;
}

}  // namespace

std::string svg_plot(const std::string& title, const std::vector<std::string>& panel_titles,
                     const std::vector<std::vector<Series>>& panels, const std::vector<double>& limits,
                     double boundary_t, const std::string& footer) {
  const double W = 1100, panel_h = 210, left = 80, right = 200, top = 50, gap = 40;
  const double H = top + panels.size() * (panel_h + gap) + 30;
  std::ostringstream o;
  o << fmt::format(
      "<svg xmlns='http://www.w3.org/2000/svg' width='{}' height='{}' font-family='sans-serif'>\n", W, H);
  o << fmt::format("<rect width='{}' height='{}' fill='white'/>\n", W, H);
  o << fmt::format("<text x='{}' y='28' font-size='18' font-weight='bold'>{}</text>\n", left,
                   svg_escape(title));
  for (size_t p = 0; p < panels.size(); ++p) {
    const double y0 = top + p * (panel_h + gap), x0 = left, pw = W - left - right;
    double tmin = 1e300, tmax = -1e300, ymin = 1e300, ymax = -1e300;
    for (const auto& s : panels[p]) {
      for (size_t i = 0; i < s.t.size(); ++i) {
        if (!std::isfinite(s.y[i])) continue;
        tmin = std::min(tmin, s.t[i]);
        tmax = std::max(tmax, s.t[i]);
        ymin = std::min(ymin, s.y[i]);
        ymax = std::max(ymax, s.y[i]);
      }
    }
    if (p < limits.size() && limits[p] > 0) {
      // Keep the limits in view, and keep a wild reference from squashing the processed curves.
      ymin = std::clamp(std::min(ymin, -limits[p] * 1.05), -limits[p] * 2.5, 0.0);
      ymax = std::clamp(std::max(ymax, limits[p] * 1.05), 0.0, limits[p] * 2.5);
    }
    if (!(ymax > ymin)) {
      ymax = ymin + 1;
    }
    const double pad = 0.05 * (ymax - ymin);
    ymin -= pad;
    ymax += pad;
    auto X = [&](double t) { return x0 + (t - tmin) / (tmax - tmin) * pw; };
    auto Y = [&](double y) { return y0 + panel_h - (y - ymin) / (ymax - ymin) * panel_h; };
    o << fmt::format("<rect x='{}' y='{}' width='{}' height='{}' fill='#fafafa' stroke='#888'/>\n", x0, y0,
                     pw, panel_h);
    o << fmt::format("<clipPath id='panel{}'><rect x='{}' y='{}' width='{}' height='{}'/></clipPath>\n", p,
                     x0, y0, pw, panel_h);
    o << fmt::format("<text x='{}' y='{}' font-size='14' font-weight='bold'>{}</text>\n", x0, y0 - 8,
                     svg_escape(panel_titles[p]));
    for (int k = 0; k <= 4; ++k) {  // y grid
      const double v = ymin + (ymax - ymin) * k / 4.0, y = Y(v);
      o << fmt::format("<line x1='{}' x2='{}' y1='{:.1f}' y2='{:.1f}' stroke='#ddd'/>\n", x0, x0 + pw, y, y);
      o << fmt::format("<text x='{}' y='{:.1f}' font-size='11' text-anchor='end'>{:.3g}</text>\n", x0 - 6,
                       y + 4, v);
    }
    for (int k = 0; k <= 6; ++k) {  // t grid
      const double v = tmin + (tmax - tmin) * k / 6.0, x = X(v);
      o << fmt::format("<line x1='{:.1f}' x2='{:.1f}' y1='{}' y2='{}' stroke='#eee'/>\n", x, x, y0,
                       y0 + panel_h);
      o << fmt::format("<text x='{:.1f}' y='{}' font-size='11' text-anchor='middle'>{:.2f} s</text>\n", x,
                       y0 + panel_h + 14, v);
    }
    if (p < limits.size() && limits[p] > 0) {
      for (double l : {limits[p], -limits[p]}) {
        o << fmt::format(
            "<line x1='{}' x2='{}' y1='{:.1f}' y2='{:.1f}' stroke='#d62728' stroke-dasharray='2,3'/>\n", x0,
            x0 + pw, Y(l), Y(l));
      }
      o << fmt::format("<text x='{}' y='{:.1f}' font-size='11' fill='#d62728'>limit ±{:.3g}</text>\n",
                       x0 + pw + 6, Y(limits[p]) + 4, limits[p]);
    }
    if (std::isfinite(boundary_t)) {
      o << fmt::format(
          "<line x1='{:.1f}' x2='{:.1f}' y1='{}' y2='{}' stroke='black' stroke-dasharray='1,3' "
          "stroke-width='1.5'/>\n",
          X(boundary_t), X(boundary_t), y0, y0 + panel_h);
      if (p == 0) {
        o << fmt::format("<text x='{:.1f}' y='{}' font-size='11'>stitch boundary</text>\n", X(boundary_t) + 4,
                         y0 + 12);
      }
    }
    double ly = y0 + 24;
    for (const auto& s : panels[p]) {
      std::string pts;
      for (size_t i = 0; i < s.t.size(); ++i) {
        if (!std::isfinite(s.y[i])) continue;
        pts += fmt::format("{:.2f},{:.2f} ", X(s.t[i]), Y(s.y[i]));
      }
      o << fmt::format(
          "<polyline clip-path='url(#panel{})' fill='none' stroke='{}' stroke-width='{}' {} points='{}'/>\n",
          p, s.color, s.width, s.dash.empty() ? "" : "stroke-dasharray='" + s.dash + "'", pts);
      if (!s.label.empty()) {
        o << fmt::format("<line x1='{}' x2='{}' y1='{}' y2='{}' stroke='{}' stroke-width='{}' {}/>\n",
                         x0 + pw + 8, x0 + pw + 34, ly, ly, s.color, s.width,
                         s.dash.empty() ? "" : "stroke-dasharray='" + s.dash + "'");
        o << fmt::format("<text x='{}' y='{}' font-size='11'>{}</text>\n", x0 + pw + 38, ly + 4,
                         svg_escape(s.label));
        ly += 16;
      }
    }
  }
  o << fmt::format("<text x='{}' y='{}' font-size='11' fill='#555'>{}</text>\n", left, H - 10,
                   svg_escape(footer));
  o << "</svg>\n";
  return o.str();
}

}  // namespace fluxvla::app
