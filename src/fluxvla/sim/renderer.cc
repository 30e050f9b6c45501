#include "fluxvla/sim/renderer.h"

#include <algorithm>
#include <cstring>

#include <fmt/format.h>

#include "fluxvla/core/error.h"

namespace fluxvla::sim {

void prepare_offscreen(mjModel* model, int width, int height, int samples) {
  model->vis.global.offwidth = std::max(model->vis.global.offwidth, width);
  model->vis.global.offheight = std::max(model->vis.global.offheight, height);
  model->vis.quality.offsamples = samples;
}

struct CameraRenderer::Impl {
  mjvScene scene;
  mjrContext context;
  mjvOption option;
  mjvCamera camera;
  std::vector<unsigned char> rows;  // bottom-up, as mjr_readPixels writes
  bool scene_made = false, context_made = false;
  ~Impl() {
    if (context_made) mjr_freeContext(&context);
    if (scene_made) mjv_freeScene(&scene);
  }
};

CameraRenderer::CameraRenderer(const mjModel* model, const RenderOptions& options)
    : model_(model), options_(options), gl_(options.backend), impl_(std::make_unique<Impl>()) {
  if (options.width < 1 || options.height < 1)
    throw InvalidArgument(
        fmt::format("renderer: frame size {}x{} must be positive", options.width, options.height));
  if (model->vis.global.offwidth < options.width || model->vis.global.offheight < options.height) {
    throw InvalidArgument(
        fmt::format("renderer: the model's offscreen buffer is {}x{}, smaller than the {}x{} frame (call "
                    "prepare_offscreen)",
                    model->vis.global.offwidth, model->vis.global.offheight, options.width, options.height));
  }
  gl_.make_current();
  mjv_defaultScene(&impl_->scene);
  mjv_makeScene(model, &impl_->scene, model->ngeom + 64);
  impl_->scene_made = true;
  impl_->scene.flags[mjRND_SHADOW] = options.shadows ? 1 : 0;
  impl_->scene.flags[mjRND_REFLECTION] = options.reflections ? 1 : 0;
  impl_->scene.flags[mjRND_SKYBOX] = 0;
  mjr_defaultContext(&impl_->context);
  mjr_makeContext(model, &impl_->context, mjFONTSCALE_100);
  impl_->context_made = true;
  mjr_setBuffer(mjFB_OFFSCREEN, &impl_->context);
  if (impl_->context.currentBuffer != mjFB_OFFSCREEN)
    throw Error(
        "renderer: the GL context has no offscreen framebuffer (mjr_setBuffer(mjFB_OFFSCREEN) failed)");
  mjv_defaultOption(&impl_->option);
  mjv_defaultCamera(&impl_->camera);
  impl_->camera.type = mjCAMERA_FIXED;
  impl_->rows.resize(static_cast<size_t>(options.width) * static_cast<size_t>(options.height) * 3);
}

CameraRenderer::~CameraRenderer() {
  try {
    gl_.make_current();  // freeing GL objects needs the context current on this thread
  } catch (...) {
  }
  impl_.reset();
}

void CameraRenderer::render(const mjData* data, int camera_id, Array* rgb) {
  if (camera_id < 0 || camera_id >= model_->ncam)
    throw InvalidArgument(
        fmt::format("renderer: camera {} out of range (the model has {})", camera_id, model_->ncam));
  const int w = options_.width, h = options_.height;
  impl_->camera.fixedcamid = camera_id;
  mjv_updateScene(model_, const_cast<mjData*>(data), &impl_->option, nullptr, &impl_->camera, mjCAT_ALL,
                  &impl_->scene);
  const mjrRect viewport{0, 0, w, h};
  mjr_render(viewport, &impl_->scene, &impl_->context);
  mjr_readPixels(impl_->rows.data(), nullptr, viewport, &impl_->context);
  if (rgb->dtype() != DType::kUInt8 || rgb->shape() != Shape{h, w, 3})
    *rgb = Array::zeros(DType::kUInt8, {h, w, 3});
  uint8_t* out = rgb->mutable_span<uint8_t>().data();
  const size_t row_bytes = static_cast<size_t>(w) * 3;
  for (int r = 0; r < h; ++r) {  // flip: OpenGL's first row is the bottom of the image
    std::memcpy(out + static_cast<size_t>(r) * row_bytes,
                impl_->rows.data() + static_cast<size_t>(h - 1 - r) * row_bytes, row_bytes);
  }
}

}  // namespace fluxvla::sim
