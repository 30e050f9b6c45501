// OffscreenGlContext: a headless OpenGL context for MuJoCo's offscreen renderer, without a window
// system and without linking any GL library.
//
// Backends, tried in this order by kAuto (FLUXVLA_GL=egl|osmesa forces one):
//   egl     libEGL.so.1 (glvnd -> Mesa) on the surfaceless platform (EGL_MESA_platform_surfaceless
//           through eglGetPlatformDisplay, so no EGL_PLATFORM environment variable is needed), an
//           OpenGL (not GLES) context with no surface: MuJoCo renders into its own framebuffer
//           object. Mesa's llvmpipe on CPU machines, the vendor driver on a GPU.
//   osmesa  libOSMesa.so.8 (Mesa's software rasterizer), a context made current on a 1x1 buffer.
// The library is dlopen'ed with RTLD_GLOBAL when the first context is made: MuJoCo looks up
// eglGetProcAddress / OSMesaGetProcAddress in the process to load its GL functions, and state-only
// simulation never touches GL at all. Measured here (Mesa 22.3 llvmpipe, 2 cores): context +
// mjr_makeContext ~120-260 ms once; see docs/sim.md for per-frame costs.
//
// Errors: construction throws fluxvla::Error naming each backend tried and why it failed (library
// missing, eglInitialize / eglCreateContext error code, OSMesa failure), with the packages that
// provide them (scripts/bootstrap installs both).
// One backend per process: MuJoCo resolves its GL functions once, through whichever loader is in
// the process, so after the first context every later one uses the same backend (asking for the
// other one is an InvalidArgument; subprocesses may choose freely).
// Thread-safety: a GL context is current on one thread at a time; make_current() binds it to the
// calling thread. One context per renderer thread.
#pragma once

#include <memory>
#include <string>

namespace fluxvla::sim {

enum class GlBackend { kAuto, kEgl, kOsMesa };

// "auto" | "egl" | "osmesa"; throws InvalidArgument otherwise.
GlBackend parse_gl_backend(const std::string& text);
// The backend this process renders through (kAuto while no context was made).
GlBackend process_gl_backend();

class OffscreenGlContext {
 public:
  // kAuto reads FLUXVLA_GL when set.
  explicit OffscreenGlContext(GlBackend backend = GlBackend::kAuto);
  ~OffscreenGlContext();
  OffscreenGlContext(const OffscreenGlContext&) = delete;
  OffscreenGlContext& operator=(const OffscreenGlContext&) = delete;

  // Binds the context to the calling thread (throws Error on failure).
  void make_current();
  // "egl (Mesa Project, llvmpipe ...)" or "osmesa".
  const std::string& description() const { return description_; }
  GlBackend backend() const { return backend_; }

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  GlBackend backend_ = GlBackend::kAuto;
  std::string description_;
};

}  // namespace fluxvla::sim
