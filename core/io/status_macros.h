// TF_RETURN_IF_ERROR for the readers and writers of core/io.
#pragma once

#include "absl/status/status.h"

#define TF_IO_CONCAT_INNER(a, b) a##b
#define TF_IO_CONCAT(a, b) TF_IO_CONCAT_INNER(a, b)
#define TF_RETURN_IF_ERROR(expr)                                       \
  do {                                                                 \
    if (::absl::Status TF_IO_CONCAT(_st, __LINE__) = (expr);           \
        !TF_IO_CONCAT(_st, __LINE__).ok())                             \
      return TF_IO_CONCAT(_st, __LINE__);                              \
  } while (0)
