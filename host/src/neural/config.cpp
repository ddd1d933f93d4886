// SPDX-License-Identifier: MIT
#include "nkd/neural/config.h"

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>

#include "nkd/core/error.h"
#include "nkd/io/json_int.h"
#include "nkd_constants.h"  // kernels/: NKD_COST_SURFACE

namespace nkd {

const char* to_string(EncoderArch a) { return a == EncoderArch::kPaper ? "paper" : "compact"; }

EncoderArch parse_encoder_arch(const std::string& s) {
  if (s == "compact") return EncoderArch::kCompact;
  if (s == "paper") return EncoderArch::kPaper;
  throw InvalidArgument("neural config: encoder.arch '" + s + "' (expected compact or paper)");
}

size_t EncoderConfig::parameter_count() const {
  size_t p = 0;
  int in = 1;
  if (arch == EncoderArch::kPaper)
    for (int w : point_widths) p += size_t(in) * size_t(w) + size_t(w), in = w;
  else
    in = summary_width();
  for (int w : hidden) p += size_t(in) * size_t(w) + size_t(w), in = w;
  return p + size_t(in) + 1;  // the last, linear layer to one output
}

int EncoderConfig::summary_width() const {
  if (arch == EncoderArch::kPaper) return point_widths.empty() ? 1 : point_widths.back();
  return hist_bins + (context ? kContextInputs : 0);
}

const char* to_string(CountGradient g) {
  switch (g) {
    case CountGradient::kNone:
      return "none";
    case CountGradient::kPaper:
      return "paper";
    case CountGradient::kMarginal:
      return "marginal";
  }
  return "?";
}

NeuralConfig NeuralConfig::paper_architecture() {
  NeuralConfig c;
  c.encoder.arch = EncoderArch::kPaper;
  c.encoder.point_widths = {128, 128, 128};
  c.encoder.hidden = {128, 64};
  return c;
}

void NeuralConfig::validate() const {
  auto bad = [](const std::string& f, const std::string& v) { throw InvalidArgument("neural config: " + f + " " + v); };
  if (depth < 1 || depth > 7) bad("depth", std::to_string(depth) + " outside [1, 7]");
  if (!(softmin_t > 0)) bad("softmin_t", "must be positive");
  if (!(count_eps > 0)) bad("count_eps", "must be positive");
  if (!(huber_delta > 0)) bad("huber_delta", "must be positive");
  if (!(bound_weight >= 0)) bad("bound_weight", "must be >= 0");
  // The cost constants: a negative or non-finite radius or cost makes every cost meaningless.
  if (!(cost.radius >= 0 && cost.radius <= 1))
    bad("radius", std::to_string(cost.radius) + " outside [0, 1] (normalised units)");
  if (!(cost.cost_traversal >= 0 && cost.cost_traversal < 1e6))
    bad("ct", std::to_string(cost.cost_traversal) + " outside [0, 1e6)");
  if (!(cost.cost_intersect > 0 && cost.cost_intersect < 1e6))
    bad("ci", std::to_string(cost.cost_intersect) + " outside (0, 1e6)");
  if (!(surface_radius >= 0 && surface_radius <= 1))
    bad("surface_radius", std::to_string(surface_radius) + " outside [0, 1] (normalised units)");
  if (surface_radius > 0 && cost.kind != CostKind::kVvh) bad("surface_radius", "is for the VVH (nn) cost only");
  if (!cost.leaf.linear()) {
    if (cost.leaf.area != (cost.kind == CostKind::kSah)) bad("leaf_term", "its measure is not the cost's");
    if (leaf_option) bad("leaf_term", "expansion prices the last level's leaves only: leaf_option must be false");
    if (!(cost.leaf.scale >= 1 && cost.leaf.scale < 1e9)) bad("leaf_term.scale", "outside [1, 1e9)");
    for (double v : cost.leaf.b)  // |b| <= 100 keeps g = exp(b . features) finite for any box
      if (!(std::abs(v) <= 100)) bad("leaf_term.b", "outside [-100, 100]");
    if (!(cost.leaf.a >= 0 && cost.leaf.a < 1e3)) bad("leaf_term.a", "outside [0, 1e3)");
  }
  if (encoder.arch == EncoderArch::kCompact && (encoder.hist_bins < 2 || encoder.hist_bins > 1024))
    bad("encoder.hist_bins", std::to_string(encoder.hist_bins) + " outside [2, 1024]");
  if (encoder.arch == EncoderArch::kPaper && encoder.context) bad("encoder.context", "is for the compact encoder only");
  if (encoder.arch == EncoderArch::kPaper && encoder.point_widths.empty())
    bad("encoder.point_widths", "empty for the paper architecture");
  for (int w : encoder.hidden)
    if (w < 1 || w > 4096) bad("encoder.hidden", std::to_string(w) + " outside [1, 4096]");
  for (int w : encoder.point_widths)
    if (w < 1 || w > 4096) bad("encoder.point_widths", std::to_string(w) + " outside [1, 4096]");
}

NeuralConfig neural_config_from_json(const std::string& text, const std::string& path) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const std::exception& e) {
    throw InputError(path, std::string("malformed JSON: ") + e.what());
  }
  NeuralConfig c;
  try {
    c.depth = json_int(j, "depth", c.depth);
    c.cost.kind = parse_cost_kind(j.value("cost", std::string(to_string(c.cost.kind))));
    c.cost.cost_traversal = j.value("ct", c.cost.cost_traversal);
    c.cost.cost_intersect = j.value("ci", c.cost.cost_intersect);
    c.cost.radius = j.value("radius", c.cost.radius);
    c.leaf_option = j.value("leaf_option", c.leaf_option);
    c.surface_radius = j.value("surface_radius", c.surface_radius);
    if (j.contains("leaf_term")) {
      // {"kind": "linear"} or {"kind": "expansion"}: the committed fit, whose a, b and the
      // primitives per sample ("scale") a file may override.
      const auto& t = j["leaf_term"];
      if (parse_leaf_term_kind(t.value("kind", std::string("linear"))) == LeafTermKind::kExpansion) {
        c.cost.leaf = fitted_leaf_term(c.cost.kind);  // its measure follows "cost"
        c.cost.leaf.a = t.value("a", c.cost.leaf.a);
        if (t.contains("b")) {
          std::vector<double> b = t["b"].get<std::vector<double>>();
          if (b.size() != c.cost.leaf.b.size()) throw InvalidArgument("neural config: leaf_term.b needs 5 values");
          std::copy(b.begin(), b.end(), c.cost.leaf.b.begin());
        }
        c.cost.leaf.scale = t.value("scale", c.cost.leaf.scale);
      }
    }
    c.softmin_t = j.value("softmin_t", c.softmin_t);
    c.count_eps = j.value("count_eps", c.count_eps);
    // Every file written before this field existed was trained with the paper's count gradient.
    const std::string cg = j.value("count_gradient", std::string("paper"));
    if (cg == "paper")
      c.count_gradient = CountGradient::kPaper;
    else if (cg == "marginal")
      c.count_gradient = CountGradient::kMarginal;
    else if (cg == "none")
      c.count_gradient = CountGradient::kNone;
    else
      throw InvalidArgument("neural config: count_gradient '" + cg + "' (expected marginal, paper or none)");
    c.huber_delta = j.value("huber_delta", c.huber_delta);
    c.bound_weight = j.value("bound_weight", c.bound_weight);
    if (j.contains("encoder")) {
      const auto& e = j["encoder"];
      c.encoder.arch = parse_encoder_arch(e.value("arch", std::string(to_string(c.encoder.arch))));
      c.encoder.hist_bins = json_int(e, "hist_bins", c.encoder.hist_bins);
      if (c.encoder.arch == EncoderArch::kPaper) c.encoder.point_widths = {128, 128, 128}, c.encoder.hidden = {128, 64};
      c.encoder.point_widths = json_int_list(e, "point_widths", c.encoder.point_widths);
      c.encoder.hidden = json_int_list(e, "hidden", c.encoder.hidden);
      c.encoder.context = e.value("context", c.encoder.context);
    }
  } catch (const InvalidArgument& e) {
    throw InputError(path, e.what());
  } catch (const std::exception& e) {
    throw InputError(path, std::string("bad field type: ") + e.what());
  }
  try {
    c.validate();
  } catch (const InvalidArgument& e) {
    throw InputError(path, e.what());
  }
  return c;
}

std::string neural_config_to_json(const NeuralConfig& c) {
  nlohmann::json j = {{"depth", c.depth},
                      {"cost", to_string(c.cost.kind)},
                      {"ct", c.cost.cost_traversal},
                      {"ci", c.cost.cost_intersect},
                      {"radius", c.cost.radius},
                      {"leaf_option", c.leaf_option},
                      {"softmin_t", c.softmin_t},
                      {"count_eps", c.count_eps},
                      {"count_gradient", to_string(c.count_gradient)},
                      {"huber_delta", c.huber_delta},
                      {"bound_weight", c.bound_weight},
                      {"encoder",
                       {{"arch", to_string(c.encoder.arch)},
                        {"hist_bins", c.encoder.hist_bins},
                        {"point_widths", c.encoder.point_widths},
                        {"hidden", c.encoder.hidden},
                        {"context", c.encoder.context}}}};
  if (!c.cost.leaf.linear())  // absent: linear (the files written before it)
    j["leaf_term"] = {{"kind", to_string(c.cost.leaf.kind)},
                      {"a", c.cost.leaf.a},
                      {"b", std::vector<double>(c.cost.leaf.b.begin(), c.cost.leaf.b.end())},
                      {"scale", c.cost.leaf.scale}};
  if (c.surface_radius > 0) j["surface_radius"] = c.surface_radius;  // absent: the measure weights
  return j.dump(2);
}

int NeuralConfig::top_kind() const {
  static_assert(NKD_COST_SAH == int(CostKind::kSah) && NKD_COST_VVH == int(CostKind::kVvh));
  return surface_radius > 0 ? NKD_COST_SURFACE : int(cost.kind);
}

}  // namespace nkd

#include "nkd/neural/shapes.h"

namespace nkd {
std::vector<EncoderLayer> encoder_layers(const EncoderConfig& c) {
  std::vector<EncoderLayer> out;
  size_t at = 0;
  int in = 1;
  auto add = [&](int w, bool relu, bool per_point) {
    EncoderLayer l;
    l.in = in;
    l.out = w;
    l.relu = relu;
    l.per_point = per_point;
    l.w = at;
    at += size_t(in) * size_t(w);
    l.b = at;
    at += size_t(w);
    out.push_back(l);
    in = w;
  };
  if (c.arch == EncoderArch::kPaper)
    for (int w : c.point_widths) add(w, true, true);
  else
    in = c.summary_width();
  for (int w : c.hidden) add(w, true, false);
  add(1, false, false);
  return out;
}
}  // namespace nkd
