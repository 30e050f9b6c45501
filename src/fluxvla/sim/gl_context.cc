#include "fluxvla/sim/gl_context.h"

#include <dlfcn.h>

#include <EGL/egl.h>
#include <EGL/eglext.h>
#include <GL/osmesa.h>

#include <cstdlib>
#include <mutex>
#include <vector>

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/sim/mujoco_handles.h"

namespace fluxvla::sim {

GlBackend parse_gl_backend(const std::string& text) {
  if (text == "auto" || text.empty()) return GlBackend::kAuto;
  if (text == "egl") return GlBackend::kEgl;
  if (text == "osmesa") return GlBackend::kOsMesa;
  throw InvalidArgument(fmt::format("GL backend '{}': use auto, egl or osmesa", text));
}

namespace {

template <class Fn>
Fn symbol(void* lib, const char* name) {
  return reinterpret_cast<Fn>(dlsym(lib, name));
}

}  // namespace

struct OffscreenGlContext::Impl {
  void* library = nullptr;
  // EGL
  EGLDisplay display = EGL_NO_DISPLAY;
  EGLContext egl_context = EGL_NO_CONTEXT;
  decltype(&eglMakeCurrent) egl_make_current = nullptr;
  decltype(&eglDestroyContext) egl_destroy_context = nullptr;
  decltype(&eglTerminate) egl_terminate = nullptr;
  decltype(&eglGetError) egl_get_error = nullptr;
  // OSMesa
  OSMesaContext osmesa_context = nullptr;
  std::vector<unsigned char> osmesa_buffer = std::vector<unsigned char>(4);
  decltype(&OSMesaMakeCurrent) osmesa_make_current = nullptr;
  decltype(&OSMesaDestroyContext) osmesa_destroy = nullptr;

  ~Impl() {
    if (egl_context != EGL_NO_CONTEXT) {
      egl_make_current(display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
      egl_destroy_context(display, egl_context);
    }
    if (display != EGL_NO_DISPLAY) egl_terminate(display);
    if (osmesa_context != nullptr) osmesa_destroy(osmesa_context);
    // The library stays loaded: MuJoCo keeps GL function pointers resolved from it.
  }

  // Returns "" on success, else why it failed.
  std::string try_egl(std::string* description) {
    library = dlopen("libEGL.so.1", RTLD_NOW | RTLD_GLOBAL);
    if (library == nullptr)
      return fmt::format("cannot load libEGL.so.1 ({}; Debian: libegl1 libegl-mesa0)", dlerror());
    auto get_proc = symbol<decltype(&eglGetProcAddress)>(library, "eglGetProcAddress");
    auto query_string = symbol<decltype(&eglQueryString)>(library, "eglQueryString");
    auto initialize = symbol<decltype(&eglInitialize)>(library, "eglInitialize");
    auto choose_config = symbol<decltype(&eglChooseConfig)>(library, "eglChooseConfig");
    auto bind_api = symbol<decltype(&eglBindAPI)>(library, "eglBindAPI");
    auto create_context = symbol<decltype(&eglCreateContext)>(library, "eglCreateContext");
    egl_make_current = symbol<decltype(&eglMakeCurrent)>(library, "eglMakeCurrent");
    egl_destroy_context = symbol<decltype(&eglDestroyContext)>(library, "eglDestroyContext");
    egl_terminate = symbol<decltype(&eglTerminate)>(library, "eglTerminate");
    egl_get_error = symbol<decltype(&eglGetError)>(library, "eglGetError");
    if (!get_proc || !query_string || !initialize || !choose_config || !bind_api || !create_context ||
        !egl_make_current || !egl_destroy_context || !egl_terminate || !egl_get_error) {
      return "libEGL.so.1 lacks EGL 1.4 entry points";
    }
    const char* client_extensions = query_string(EGL_NO_DISPLAY, EGL_EXTENSIONS);
    const std::string extensions = client_extensions ? client_extensions : "";
    if (extensions.find("EGL_MESA_platform_surfaceless") != std::string::npos) {
      auto get_platform_display =
          reinterpret_cast<PFNEGLGETPLATFORMDISPLAYEXTPROC>(get_proc("eglGetPlatformDisplayEXT"));
      if (get_platform_display != nullptr)
        display = get_platform_display(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, nullptr);
    }
    if (display == EGL_NO_DISPLAY) {
      auto get_display = symbol<decltype(&eglGetDisplay)>(library, "eglGetDisplay");
      if (get_display) display = get_display(EGL_DEFAULT_DISPLAY);
    }
    if (display == EGL_NO_DISPLAY)
      return "no EGL display (neither the surfaceless platform nor a default display)";
    EGLint major = 0, minor = 0;
    if (initialize(display, &major, &minor) != EGL_TRUE) {
      const EGLint code = egl_get_error();
      display = EGL_NO_DISPLAY;
      return fmt::format("eglInitialize failed (0x{:x})", code);
    }
    const EGLint attributes[] = {EGL_RED_SIZE,
                                 8,
                                 EGL_GREEN_SIZE,
                                 8,
                                 EGL_BLUE_SIZE,
                                 8,
                                 EGL_ALPHA_SIZE,
                                 8,
                                 EGL_DEPTH_SIZE,
                                 24,
                                 EGL_STENCIL_SIZE,
                                 8,
                                 EGL_COLOR_BUFFER_TYPE,
                                 EGL_RGB_BUFFER,
                                 EGL_SURFACE_TYPE,
                                 EGL_PBUFFER_BIT,
                                 EGL_RENDERABLE_TYPE,
                                 EGL_OPENGL_BIT,
                                 EGL_NONE};
    EGLConfig config = nullptr;
    EGLint num_configs = 0;
    if (choose_config(display, attributes, &config, 1, &num_configs) != EGL_TRUE || num_configs < 1)
      return fmt::format("no RGBA8 / depth 24 / OpenGL EGL config (0x{:x})", egl_get_error());
    if (bind_api(EGL_OPENGL_API) != EGL_TRUE)
      return fmt::format("eglBindAPI(OpenGL) failed (0x{:x})", egl_get_error());
    egl_context = create_context(display, config, EGL_NO_CONTEXT, nullptr);
    if (egl_context == EGL_NO_CONTEXT)
      return fmt::format("eglCreateContext failed (0x{:x})", egl_get_error());
    if (egl_make_current(display, EGL_NO_SURFACE, EGL_NO_SURFACE, egl_context) != EGL_TRUE)
      return fmt::format("eglMakeCurrent without a surface failed (0x{:x})", egl_get_error());
    const char* vendor = query_string(display, EGL_VENDOR);
    *description = fmt::format("egl {}.{} ({})", major, minor, vendor ? vendor : "unknown vendor");
    return "";
  }

  std::string try_osmesa(std::string* description) {
    library = dlopen("libOSMesa.so.8", RTLD_NOW | RTLD_GLOBAL);
    if (library == nullptr)
      return fmt::format("cannot load libOSMesa.so.8 ({}; Debian: libosmesa6)", dlerror());
    auto create = symbol<decltype(&OSMesaCreateContextExt)>(library, "OSMesaCreateContextExt");
    osmesa_make_current = symbol<decltype(&OSMesaMakeCurrent)>(library, "OSMesaMakeCurrent");
    osmesa_destroy = symbol<decltype(&OSMesaDestroyContext)>(library, "OSMesaDestroyContext");
    if (!create || !osmesa_make_current || !osmesa_destroy)
      return "libOSMesa.so.8 lacks the OSMesa entry points";
    osmesa_context = create(OSMESA_RGBA, 24, 8, 8, nullptr);
    if (osmesa_context == nullptr) return "OSMesaCreateContextExt failed";
    if (osmesa_make_current(osmesa_context, osmesa_buffer.data(), GL_UNSIGNED_BYTE, 1, 1) != GL_TRUE)
      return "OSMesaMakeCurrent failed";
    *description = "osmesa";
    return "";
  }
};

namespace {

// MuJoCo resolves its GL entry points once per process through whichever loader is present, so
// a process keeps the first backend that worked.
std::mutex process_backend_mutex;
GlBackend process_backend = GlBackend::kAuto;

const char* backend_name(GlBackend b) {
  return b == GlBackend::kEgl ? "egl" : b == GlBackend::kOsMesa ? "osmesa" : "auto";
}

}  // namespace

GlBackend process_gl_backend() {
  std::lock_guard<std::mutex> lock(process_backend_mutex);
  return process_backend;
}

OffscreenGlContext::OffscreenGlContext(GlBackend backend) {
  install_mujoco_handlers();
  if (backend == GlBackend::kAuto) {
    const char* env = std::getenv("FLUXVLA_GL");
    if (env != nullptr) backend = parse_gl_backend(env);
  }
  std::lock_guard<std::mutex> lock(process_backend_mutex);
  if (process_backend != GlBackend::kAuto) {
    if (backend != GlBackend::kAuto && backend != process_backend) {
      throw InvalidArgument(
          fmt::format("GL backend {}: this process already renders through {} (MuJoCo loads its GL functions "
                      "once per process; "
                      "use one backend per process)",
                      backend_name(backend), backend_name(process_backend)));
    }
    backend = process_backend;
  }
  std::vector<GlBackend> order;
  if (backend == GlBackend::kAuto)
    order = {GlBackend::kEgl, GlBackend::kOsMesa};
  else
    order = {backend};
  std::string failures;
  for (const GlBackend b : order) {
    auto impl = std::make_unique<Impl>();
    std::string description;
    const std::string why =
        b == GlBackend::kEgl ? impl->try_egl(&description) : impl->try_osmesa(&description);
    if (why.empty()) {
      impl_ = std::move(impl);
      backend_ = b;
      process_backend = b;
      description_ = description;
      return;
    }
    failures +=
        fmt::format("{}{}: {}", failures.empty() ? "" : "; ", b == GlBackend::kEgl ? "egl" : "osmesa", why);
  }
  throw Error(fmt::format(
      "no offscreen OpenGL context for rendering ({}). Install Mesa's EGL or OSMesa (scripts/bootstrap "
      "does), "
      "or choose one with FLUXVLA_GL=egl|osmesa; state-only tasks need no rendering (cameras: [])",
      failures));
}

OffscreenGlContext::~OffscreenGlContext() = default;

void OffscreenGlContext::make_current() {
  if (backend_ == GlBackend::kEgl) {
    if (impl_->egl_make_current(impl_->display, EGL_NO_SURFACE, EGL_NO_SURFACE, impl_->egl_context) !=
        EGL_TRUE)
      throw Error(fmt::format("eglMakeCurrent failed (0x{:x})", impl_->egl_get_error()));
  } else if (impl_->osmesa_make_current(impl_->osmesa_context, impl_->osmesa_buffer.data(), GL_UNSIGNED_BYTE,
                                        1, 1) != GL_TRUE) {
    throw Error("OSMesaMakeCurrent failed");
  }
}

}  // namespace fluxvla::sim
