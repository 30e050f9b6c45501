// CameraRenderer: RGB frames of a model's fixed cameras through MuJoCo's classic offscreen
// renderer (mjvScene -> mjr_render -> mjr_readPixels) on an OffscreenGlContext.
//
//   CameraRenderer r(model, {.width = 224, .height = 224});
//   r.render(data, camera_id, &frame);   // frame: uint8 [224, 224, 3], row 0 = top of the image
//
// The offscreen framebuffer is sized by the model (mjModel::vis.global.offwidth / offheight,
// which must be >= the frame size; prepare_offscreen() sets them before sharing a model) and
// multisampling by vis.quality.offsamples. Shadows and reflections are off by default: they cost
// several times the frame on Mesa's llvmpipe and policies are trained on whatever the sim shows.
// Setup (context, scene, framebuffer, row buffer) allocates; render() does not (the output Array
// is written in place when it already has the frame's shape).
// Thread-safety: one renderer per thread (it owns a GL context current on that thread); the
// model is read-only. Errors: construction throws Error when no GL context can be made (see
// gl_context.h) or the model's offscreen buffer is too small (naming both sizes).
#pragma once

#include <memory>
#include <vector>

#include "fluxvla/core/array.h"
#include "fluxvla/sim/gl_context.h"
#include "fluxvla/sim/mujoco_handles.h"

namespace fluxvla::sim {

struct RenderOptions {
  int width = 224;
  int height = 224;
  bool shadows = false;
  bool reflections = false;
  GlBackend backend = GlBackend::kAuto;
};

// Sets the model's offscreen buffer to at least width x height and its MSAA samples (0 = none).
void prepare_offscreen(mjModel* model, int width, int height, int samples = 0);

class CameraRenderer {
 public:
  CameraRenderer(const mjModel* model, const RenderOptions& options);
  ~CameraRenderer();
  CameraRenderer(const CameraRenderer&) = delete;
  CameraRenderer& operator=(const CameraRenderer&) = delete;

  // Renders fixed camera `camera_id` (0 <= id < model->ncam) of `data`'s state into `*rgb`
  // (uint8 [height, width, 3], reallocated only when its shape differs).
  void render(const mjData* data, int camera_id, Array* rgb);

  const RenderOptions& options() const { return options_; }
  const std::string& gl_description() const { return gl_.description(); }

 private:
  const mjModel* model_;
  RenderOptions options_;
  OffscreenGlContext gl_;
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace fluxvla::sim
