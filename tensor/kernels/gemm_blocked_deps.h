#pragma once
// What gemm_blocked.h uses from other headers. The ISA files include this before their
// `#pragma GCC target` (see gemm_blocked.h), so that none of it is compiled for their ISA.
#include <xmmintrin.h>

#include <cstddef>
#include <cstdint>

#include "tensor/kernels/gemm_internal.h"
#include "tensor/memory.h"
