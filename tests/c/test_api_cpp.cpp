// The C API test compiled as C++17: the header must be usable from C++ unchanged.
#include "test_api.c"
