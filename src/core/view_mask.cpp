#include "segue/core/view_mask.hpp"

#include <cstring>
#include <stdexcept>
#include <string>

namespace segue {

namespace {
constexpr double kTwoPi = 6.283185307179586476925286766559;
}

const ViewMaskConfig& ViewMaskConfig::checkValid() const {
  if (!std::isfinite(hfov_rad) || !(hfov_rad > 0.0) || hfov_rad > kTwoPi + 1e-9) {
    throw std::invalid_argument("ViewMaskConfig: hfov_rad must be in (0, 2*pi], got " +
                                std::to_string(hfov_rad));
  }
  if (!std::isfinite(max_range_m) || !(max_range_m > 0.0)) {
    throw std::invalid_argument("ViewMaskConfig: max_range_m must be finite and > 0");
  }
  if (!std::isfinite(min_range_m) || min_range_m < 0.0 || min_range_m >= max_range_m) {
    throw std::invalid_argument("ViewMaskConfig: min_range_m must be in [0, max_range_m)");
  }
  if (occupied_threshold < 1 || occupied_threshold > 100) {
    throw std::invalid_argument("ViewMaskConfig: occupied_threshold must be in [1, 100]");
  }
  return *this;
}

std::shared_ptr<const RayFan> ViewMaskConfig::fanFor(double resolution_m) const {
  if (!(resolution_m > 0.0) || !std::isfinite(resolution_m)) {
    throw std::invalid_argument("ViewMaskConfig: grid resolution_m must be finite and > 0");
  }
  const double max_cells = max_range_m / resolution_m;
  if (max_cells > RayFan::kMaxRangeCells) {
    throw std::invalid_argument("ViewMaskConfig: max_range_m is more than " +
                                std::to_string(static_cast<int>(RayFan::kMaxRangeCells)) +
                                " cells of the grid");
  }
  return RayFan::cached(max_cells, min_range_m / resolution_m);
}

std::array<uint8_t, 256> ViewMaskConfig::blockingTable() const {
  std::array<uint8_t, 256> table{};
  OccupancyConvention conv;
  conv.occupied_threshold = occupied_threshold;
  for (int v = -128; v < 128; ++v) {
    const auto value = static_cast<int8_t>(v);
    const bool blocks = conv.isOccupied(value) || (conv.isUnknown(value) && !unknown_is_transparent);
    table[static_cast<uint8_t>(value)] = blocks ? 1 : 0;
  }
  return table;
}

ViewOrigin viewOrigin(const OccupancyView& occupancy, const uint8_t* blocks, double x_m, double y_m) {
  const GridGeometry& g = occupancy.geometry();
  const double fx = std::floor(g.toCellX(x_m));
  const double fy = std::floor(g.toCellY(y_m));
  ViewOrigin o;
  if (!(fx >= 0.0 && fx < g.width && fy >= 0.0 && fy < g.height)) return o;
  o.cx = static_cast<int>(fx);
  o.cy = static_cast<int>(fy);
  o.valid = blocks[static_cast<uint8_t>(occupancy(o.cx, o.cy))] == 0;
  return o;
}

namespace {

//! Marks the visible cells of the cone.
struct MarkVisible {
  uint8_t* mask;
  void visit(uint32_t /*rank*/, uint32_t counted, std::ptrdiff_t cell) const {
    mask[cell] |= static_cast<uint8_t>(counted);
  }
};

}  // namespace

void computeViewMask(const OccupancyView& occupancy, const Pose2D& pose, const ViewMaskConfig& config,
                     uint8_t* mask) {
  config.checkValid();
  if (!std::isfinite(pose.x_m) || !std::isfinite(pose.y_m) || !std::isfinite(pose.yaw_rad)) {
    throw std::invalid_argument("computeViewMask: pose must be finite");
  }
  const GridGeometry& g = occupancy.geometry();
  std::memset(mask, 0, g.size());
  const auto fan = config.fanFor(g.resolution_m);
  const auto blocks = config.blockingTable();
  const ViewOrigin origin = viewOrigin(occupancy, blocks.data(), pose.x_m, pose.y_m);
  if (!origin.valid) return;
  if (fan->originVisible()) mask[g.index(origin.cx, origin.cy)] = 1;
  const std::vector<int32_t> offsets = fan->linearOffsets(g.width);
  std::vector<uint64_t> shadow(fan->shadowWords());
  FanWalkContext ctx;
  ctx.offsets = offsets.data();
  ctx.occupancy = occupancy.data();
  ctx.blocking = blocks.data();
  ctx.width = g.width;
  ctx.height = g.height;
  ctx.origin_cx = origin.cx;
  ctx.origin_cy = origin.cy;
  MarkVisible action{mask};
  fan->forEachVisible(ctx, fan->ranksForCone(pose.yaw_rad, config.hfov_rad), shadow.data(), action);
}

}  // namespace segue
