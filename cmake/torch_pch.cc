// Translation unit that owns the shared libtorch precompiled header (see FluxvlaTorch.cmake).
#include <torch/torch.h>
