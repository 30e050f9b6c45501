# Checks that the libtorch stack scripts/bootstrap installs is wired as DESIGN.md section 2
# requires (OpenBLAS behind libtorch, the shared precompiled header builds and links).
fluxvla_add_test(stack_libtorch_test SOURCES libtorch_test.cc LIBS fluxvla::core LABELS stack)
fluxvla_use_torch(stack_libtorch_test)
