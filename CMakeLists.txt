# Top-level CMake project: builds the C tests of the C API and registers every language's tests
# (C, C as C++, Python, C#) in ctest. The library itself is built by cargo.
#
#   cmake -S . -B build -DLGEKF_PYTHON=$PWD/.venv/bin/python && cmake --build build && ctest --test-dir build
#
# Downstream C/C++ projects (cpp-example/) link the imported target `lgekf::lgekf`.
cmake_minimum_required(VERSION 3.16)

# The version comes from Cargo.toml, so there is one source of truth.
file(STRINGS "${CMAKE_CURRENT_SOURCE_DIR}/Cargo.toml" _lgekf_version_line REGEX "^version = ")
string(REGEX MATCH "[0-9]+\\.[0-9]+\\.[0-9]+" LGEKF_CARGO_VERSION "${_lgekf_version_line}")
project(lgekf VERSION ${LGEKF_CARGO_VERSION} LANGUAGES C CXX)

option(LGEKF_CARGO_BUILD "Run cargo to build liblgekf before the tests" ON)
set(LGEKF_CARGO_PROFILE "debug" CACHE STRING "Cargo profile of the library: debug or release")
option(LGEKF_REQUIRE_ALL "Fail instead of skipping when Python, mono or valgrind is missing" OFF)
option(LGEKF_SANITIZE "Build the C tests with AddressSanitizer + UndefinedBehaviorSanitizer" ON)
option(LGEKF_CPP_EXAMPLE "Build cpp-example/ when it exists" ON)
set(LGEKF_PYTHON "" CACHE FILEPATH "Python interpreter with numpy and pytest (default: .venv/bin/python)")

if(DEFINED ENV{CARGO_TARGET_DIR})
  set(_lgekf_target_dir "$ENV{CARGO_TARGET_DIR}")
else()
  set(_lgekf_target_dir "${CMAKE_CURRENT_SOURCE_DIR}/target")
endif()
set(LGEKF_LIB_DIR "${_lgekf_target_dir}/${LGEKF_CARGO_PROFILE}" CACHE PATH "Directory of liblgekf")
set(LGEKF_LIBRARY "${LGEKF_LIB_DIR}/${CMAKE_SHARED_LIBRARY_PREFIX}lgekf${CMAKE_SHARED_LIBRARY_SUFFIX}")
set(LGEKF_INCLUDE_DIR "${CMAKE_CURRENT_SOURCE_DIR}/include")

function(lgekf_missing what)
  if(LGEKF_REQUIRE_ALL)
    message(FATAL_ERROR "lgekf: ${what} is required (LGEKF_REQUIRE_ALL=ON)")
  else()
    message(WARNING "lgekf: ${what} not found; its tests are skipped")
  endif()
endfunction()

# --- the library, built by cargo --------------------------------------------------------------
if(LGEKF_CARGO_BUILD)
  find_program(CARGO cargo HINTS "$ENV{HOME}/.cargo/bin" REQUIRED)
  set(_lgekf_profile_flag "")
  if(LGEKF_CARGO_PROFILE STREQUAL "release")
    set(_lgekf_profile_flag "--release")
  endif()
  add_custom_target(lgekf_cargo ALL
    COMMAND "${CARGO}" build --lib --locked ${_lgekf_profile_flag}
    WORKING_DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}"
    BYPRODUCTS "${LGEKF_LIBRARY}"
    COMMENT "cargo build --lib (liblgekf, ${LGEKF_CARGO_PROFILE})"
    USES_TERMINAL)
else()
  add_custom_target(lgekf_cargo)
endif()

add_library(lgekf SHARED IMPORTED GLOBAL)
set_target_properties(lgekf PROPERTIES
  IMPORTED_LOCATION "${LGEKF_LIBRARY}"
  IMPORTED_NO_SONAME TRUE
  INTERFACE_INCLUDE_DIRECTORIES "${LGEKF_INCLUDE_DIR}")
add_library(lgekf::lgekf ALIAS lgekf)

enable_testing()

# --- C tests: C11 and C++17, sanitizers, valgrind ---------------------------------------------
set(_lgekf_warnings -Wall -Wextra -Wpedantic -Werror)
set(_lgekf_sanitizers -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
set(_lgekf_c_parts flow gimbal bad_inputs)

function(lgekf_c_test name source sanitize)
  add_executable(${name} "${source}")
  add_dependencies(${name} lgekf_cargo)
  target_link_libraries(${name} PRIVATE lgekf::lgekf m)
  target_compile_options(${name} PRIVATE ${_lgekf_warnings})
  set_target_properties(${name} PROPERTIES
    C_STANDARD 11 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF
    CXX_STANDARD 17 CXX_STANDARD_REQUIRED ON CXX_EXTENSIONS OFF
    BUILD_RPATH "${LGEKF_LIB_DIR}")
  if(sanitize)
    target_compile_options(${name} PRIVATE ${_lgekf_sanitizers})
    target_link_options(${name} PRIVATE ${_lgekf_sanitizers})
    foreach(part ${_lgekf_c_parts})
      add_test(NAME ${name}.${part} COMMAND ${name} ${part})
      set_tests_properties(${name}.${part} PROPERTIES ENVIRONMENT
        "ASAN_OPTIONS=detect_leaks=1:strict_string_checks=1:detect_stack_use_after_return=1;UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1")
    endforeach()
  endif()
endfunction()

if(LGEKF_SANITIZE)
  lgekf_c_test(c_api_c11_asan tests/c/test_api.c ON)
  lgekf_c_test(c_api_cpp17_asan tests/c/test_api_cpp.cpp ON)
endif()
# The same test without sanitizers, for valgrind (which cannot run ASan binaries).
lgekf_c_test(c_api_c11 tests/c/test_api.c OFF)

find_program(VALGRIND valgrind)
if(VALGRIND)
  add_test(NAME c_api_c11.valgrind COMMAND "${VALGRIND}" --error-exitcode=1 --leak-check=full
    --show-leak-kinds=definite,indirect --errors-for-leak-kinds=definite,indirect
    --track-origins=yes $<TARGET_FILE:c_api_c11> all)
else()
  add_test(NAME c_api_c11.all COMMAND c_api_c11 all)
  lgekf_missing("valgrind")
endif()

# Every function of the header is exported by the shared library, and nothing else named lgekf_.
find_program(NM nm)
if(NM)
  add_test(NAME c_api.symbols
    COMMAND sh "${CMAKE_CURRENT_SOURCE_DIR}/tests/c/check_symbols.sh" "${LGEKF_INCLUDE_DIR}/lgekf.h" "${LGEKF_LIBRARY}")
else()
  lgekf_missing("nm (binutils)")
endif()

# --- Python (ctypes) --------------------------------------------------------------------------
if(NOT LGEKF_PYTHON AND EXISTS "${CMAKE_CURRENT_SOURCE_DIR}/.venv/bin/python")
  set(LGEKF_PYTHON "${CMAKE_CURRENT_SOURCE_DIR}/.venv/bin/python")
endif()
set(_lgekf_python_ok FALSE)
if(LGEKF_PYTHON)
  execute_process(COMMAND "${LGEKF_PYTHON}" -c "import numpy, pytest"
    RESULT_VARIABLE _lgekf_py_rc OUTPUT_QUIET ERROR_QUIET)
  if(_lgekf_py_rc EQUAL 0)
    set(_lgekf_python_ok TRUE)
  endif()
endif()
if(_lgekf_python_ok)
  add_test(NAME python.pytest
    COMMAND "${LGEKF_PYTHON}" -m pytest -q -p no:cacheprovider "${CMAKE_CURRENT_SOURCE_DIR}/bindings/python/tests"
    WORKING_DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}/bindings/python")
  set_tests_properties(python.pytest PROPERTIES ENVIRONMENT
    "LGEKF_LIBRARY=${LGEKF_LIBRARY};PYTHONPATH=${CMAKE_CURRENT_SOURCE_DIR}/bindings/python")
else()
  lgekf_missing("a Python with numpy and pytest (LGEKF_PYTHON)")
endif()

# --- C# (P/Invoke), compiled with mono's mcs --------------------------------------------------
find_program(MCS mcs)
find_program(MONO mono)
if(MCS AND MONO)
  set(_cs "${CMAKE_CURRENT_SOURCE_DIR}/bindings/csharp")
  set(_dll "${CMAKE_CURRENT_BINARY_DIR}/Lgekf.dll")
  set(_exe "${CMAKE_CURRENT_BINARY_DIR}/LgekfTest.exe")
  add_custom_command(OUTPUT "${_dll}"
    COMMAND "${MCS}" -nologo -warnaserror+ -target:library "-out:${_dll}" "${_cs}/Lgekf.cs"
    DEPENDS "${_cs}/Lgekf.cs" COMMENT "mcs Lgekf.dll")
  add_custom_command(OUTPUT "${_exe}"
    COMMAND "${MCS}" -nologo -warnaserror+ "-r:${_dll}" "-out:${_exe}" "${_cs}/tests/LgekfTest.cs"
    DEPENDS "${_dll}" "${_cs}/tests/LgekfTest.cs" COMMENT "mcs LgekfTest.exe")
  add_custom_target(lgekf_csharp ALL DEPENDS "${_exe}" lgekf_cargo)
  add_test(NAME csharp.mono COMMAND "${MONO}" --debug "${_exe}")
  set_tests_properties(csharp.mono PROPERTIES ENVIRONMENT "LD_LIBRARY_PATH=${LGEKF_LIB_DIR}")
else()
  lgekf_missing("mono (mcs and mono)")
endif()

# --- the C++ example (KDL comparison), when present -------------------------------------------
if(LGEKF_CPP_EXAMPLE AND EXISTS "${CMAKE_CURRENT_SOURCE_DIR}/cpp-example/CMakeLists.txt")
  add_subdirectory(cpp-example)
endif()
