// A small dependency-free SVG line-plot renderer for the CLI's diagnostic pictures
// (`fluxvla postprocess plot`): stacked panels sharing a time axis, per-panel symmetric limit
// lines, an optional vertical boundary marker, a legend per panel and a footer line.
#pragma once

#include <string>
#include <vector>

namespace fluxvla::app {

// One curve: samples (t[i], y[i]) (equal lengths; non-finite y are skipped), SVG stroke colour,
// dash pattern ("" = solid), stroke width and legend label ("" = no legend entry).
struct Series {
  std::vector<double> t, y;
  std::string color;
  std::string dash;
  double width = 1.6;
  std::string label;
};

// A complete SVG document. panels[p] is drawn under panel_titles[p] (same length); limits[p] > 0
// draws dashed lines at +-limits[p] and keeps them in view (the y range is clipped to 2.5x the
// limit so a wild curve does not squash the others); a finite boundary_t draws a vertical marker
// labelled "stitch boundary". Text is XML-escaped.
std::string svg_plot(const std::string& title, const std::vector<std::string>& panel_titles,
                     const std::vector<std::vector<Series>>& panels, const std::vector<double>& limits,
                     double boundary_t, const std::string& footer);

}  // namespace fluxvla::app
