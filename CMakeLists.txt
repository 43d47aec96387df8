# Top-level CMake project: builds liblgekf and the `lgekf` command-line tool with cargo, installs
# and exports them for C/C++ users. With -DLGEKF_BUILD_TESTS=ON (scripts/test.sh sets it) it also
# builds the C tests of the C API and cpp-example/, and registers every language's tests in ctest
# (cargo test, rustfmt and clippy, C, C as C++, C++ beside KDL, Python, C#, packaging).
#
#   cmake -S . -B build && cmake --build build        # the library and the CLI only
#   cmake --install build --prefix /usr/local         # lgekf.h, liblgekf.so/.a, bin/lgekf, the
#                                                     # built-in model in share/lgekf, CMake package, lgekf.pc
#   cmake -S . -B build -DLGEKF_BUILD_TESTS=ON -DLGEKF_PYTHON=$PWD/.venv/bin/python &&
#     cmake --build build && ctest --test-dir build  # everything, as scripts/test.sh
#
# Downstream C/C++ projects link `lgekf::lgekf` (shared) or `lgekf::lgekf_static`: in this tree
# directly, elsewhere through find_package(lgekf CONFIG) on the installed package or on this build
# tree (-DCMAKE_PREFIX_PATH=<build>), or through pkg-config (lgekf, lgekf-static).
cmake_minimum_required(VERSION 3.16)

# The version comes from Cargo.toml, so there is one source of truth.
file(STRINGS "${CMAKE_CURRENT_SOURCE_DIR}/Cargo.toml" _lgekf_version_line REGEX "^version = ")
string(REGEX MATCH "[0-9]+\\.[0-9]+\\.[0-9]+" LGEKF_CARGO_VERSION "${_lgekf_version_line}")
project(lgekf VERSION ${LGEKF_CARGO_VERSION} LANGUAGES C CXX)

option(LGEKF_CARGO_BUILD "Run cargo to build liblgekf (and the CLI)" ON)
set(LGEKF_CARGO_PROFILE "release" CACHE STRING "Cargo profile of the library and the CLI: release (default) or debug")
option(LGEKF_CLI "Build and install the lgekf command-line tool (crates/cli)" ON)
option(LGEKF_BUILD_TESTS "Build the tests and examples (C tests, cpp-example, bindings) and register them in ctest" OFF)
option(LGEKF_REQUIRE_ALL "Fail instead of skipping when Python, mono or valgrind is missing" OFF)
option(LGEKF_SANITIZE "Build the C tests with AddressSanitizer + UndefinedBehaviorSanitizer" ON)
option(LGEKF_CPP_EXAMPLE "Build cpp-example/ when it exists (with LGEKF_BUILD_TESTS)" ON)
option(LGEKF_CARGO_TEST "Register `cargo test`, rustfmt and clippy as ctests (with LGEKF_BUILD_TESTS)" ON)
option(LGEKF_PACKAGING_TEST "Register the ctest that installs lgekf and builds against the installed package (with LGEKF_BUILD_TESTS)" ON)
set(LGEKF_PYTHON "" CACHE FILEPATH "Python interpreter with numpy and pytest (default: .venv/bin/python)")

if(DEFINED ENV{CARGO_TARGET_DIR})
  set(_lgekf_target_dir "$ENV{CARGO_TARGET_DIR}")
else()
  set(_lgekf_target_dir "${CMAKE_CURRENT_SOURCE_DIR}/target")
endif()
# Directory of liblgekf: cargo's <target dir>/<profile> unless set to another one (a default left
# in the cache by an earlier configure follows a change of LGEKF_CARGO_PROFILE).
if(NOT LGEKF_LIB_DIR OR LGEKF_LIB_DIR STREQUAL "${_lgekf_target_dir}/debug"
   OR LGEKF_LIB_DIR STREQUAL "${_lgekf_target_dir}/release")
  set(LGEKF_LIB_DIR "${_lgekf_target_dir}/${LGEKF_CARGO_PROFILE}" CACHE PATH
    "Directory of liblgekf (default: cargo's <target dir>/<LGEKF_CARGO_PROFILE>)" FORCE)
endif()
set(LGEKF_LIBRARY "${LGEKF_LIB_DIR}/${CMAKE_SHARED_LIBRARY_PREFIX}lgekf${CMAKE_SHARED_LIBRARY_SUFFIX}")
set(LGEKF_STATIC_LIBRARY "${LGEKF_LIB_DIR}/${CMAKE_STATIC_LIBRARY_PREFIX}lgekf${CMAKE_STATIC_LIBRARY_SUFFIX}")
set(LGEKF_CLI_PROGRAM "${LGEKF_LIB_DIR}/lgekf${CMAKE_EXECUTABLE_SUFFIX}")
set(LGEKF_INCLUDE_DIR "${CMAKE_CURRENT_SOURCE_DIR}/include")
# The built-in full-body model (URDF and marker layouts) the CLI and lgekf-core embed.
set(LGEKF_ASSETS_DIR "${CMAKE_CURRENT_SOURCE_DIR}/crates/core/assets")

function(lgekf_missing what)
  if(LGEKF_REQUIRE_ALL)
    message(FATAL_ERROR "lgekf: ${what} is required (LGEKF_REQUIRE_ALL=ON)")
  else()
    message(WARNING "lgekf: ${what} not found; its tests are skipped")
  endif()
endfunction()

# --- the library, built by cargo --------------------------------------------------------------
find_program(CARGO cargo HINTS "$ENV{HOME}/.cargo/bin")
if(LGEKF_CARGO_BUILD)
  if(NOT CARGO)
    message(FATAL_ERROR "lgekf: cargo not found (install Rust, or -DLGEKF_CARGO_BUILD=OFF with a built library)")
  endif()
  set(_lgekf_profile_flag "")
  if(LGEKF_CARGO_PROFILE STREQUAL "release")
    set(_lgekf_profile_flag "--release")
  endif()
  set(_lgekf_cli_command "")
  set(_lgekf_cli_byproduct "")
  set(_lgekf_cli_comment "")
  if(LGEKF_CLI)
    set(_lgekf_cli_command COMMAND "${CARGO}" build -p lgekf-cli --bin lgekf --locked ${_lgekf_profile_flag})
    set(_lgekf_cli_byproduct "${LGEKF_CLI_PROGRAM}")
    set(_lgekf_cli_comment " and -p lgekf-cli (the lgekf CLI)")
  endif()
  add_custom_target(lgekf_cargo ALL
    COMMAND "${CARGO}" build -p lgekf --lib --locked ${_lgekf_profile_flag}
    ${_lgekf_cli_command}
    WORKING_DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}"
    BYPRODUCTS "${LGEKF_LIBRARY}" "${LGEKF_STATIC_LIBRARY}" ${_lgekf_cli_byproduct}
    COMMENT "cargo build -p lgekf --lib${_lgekf_cli_comment} (${LGEKF_CARGO_PROFILE})"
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

# The static library needs the system libraries of Rust's std (rustc --print native-static-libs
# on Linux: -lgcc_s -lutil -lrt -lpthread -lm -ldl -lc).
find_package(Threads REQUIRED)
set(LGEKF_NATIVE_STATIC_LIBS gcc_s util rt ${CMAKE_DL_LIBS} m c)
list(REMOVE_DUPLICATES LGEKF_NATIVE_STATIC_LIBS)
add_library(lgekf_static STATIC IMPORTED GLOBAL)
set_target_properties(lgekf_static PROPERTIES
  IMPORTED_LOCATION "${LGEKF_STATIC_LIBRARY}"
  IMPORTED_LINK_INTERFACE_LANGUAGES "C"
  INTERFACE_INCLUDE_DIRECTORIES "${LGEKF_INCLUDE_DIR}"
  INTERFACE_LINK_LIBRARIES "Threads::Threads;${LGEKF_NATIVE_STATIC_LIBS}")
add_library(lgekf::lgekf_static ALIAS lgekf_static)

# --- packaging: install rules, CMake package (installed and build tree), pkg-config -------------
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
set(_lgekf_cmake_dir "${CMAKE_INSTALL_LIBDIR}/cmake/lgekf")
set(_lgekf_pc_dir "${CMAKE_INSTALL_LIBDIR}/pkgconfig")
set(_lgekf_ldflags "")
foreach(_l pthread ${LGEKF_NATIVE_STATIC_LIBS})
  string(APPEND _lgekf_ldflags " -l${_l}")
endforeach()
string(STRIP "${_lgekf_ldflags}" LGEKF_NATIVE_STATIC_LDFLAGS)

# The installed package: paths relative to the install prefix, so `cmake --install --prefix`
# and a moved tree both work.
set(LGEKF_CONFIG_INCLUDE_DIR "${CMAKE_INSTALL_INCLUDEDIR}")
set(LGEKF_CONFIG_SHARED_LIBRARY "${CMAKE_INSTALL_LIBDIR}/${CMAKE_SHARED_LIBRARY_PREFIX}lgekf${CMAKE_SHARED_LIBRARY_SUFFIX}")
set(LGEKF_CONFIG_STATIC_LIBRARY "${CMAKE_INSTALL_LIBDIR}/${CMAKE_STATIC_LIBRARY_PREFIX}lgekf${CMAKE_STATIC_LIBRARY_SUFFIX}")
configure_package_config_file(cmake/lgekfConfig.cmake.in
  "${CMAKE_CURRENT_BINARY_DIR}/install/lgekfConfig.cmake"
  INSTALL_DESTINATION "${_lgekf_cmake_dir}"
  PATH_VARS LGEKF_CONFIG_INCLUDE_DIR LGEKF_CONFIG_SHARED_LIBRARY LGEKF_CONFIG_STATIC_LIBRARY)
# The build-tree package (find_package with -DCMAKE_PREFIX_PATH=<this build dir>): absolute paths
# into the checkout and cargo's target directory.
set(LGEKF_CONFIG_INCLUDE_DIR "${LGEKF_INCLUDE_DIR}")
set(LGEKF_CONFIG_SHARED_LIBRARY "${LGEKF_LIBRARY}")
set(LGEKF_CONFIG_STATIC_LIBRARY "${LGEKF_STATIC_LIBRARY}")
configure_package_config_file(cmake/lgekfConfig.cmake.in
  "${CMAKE_CURRENT_BINARY_DIR}/lgekfConfig.cmake"
  INSTALL_DESTINATION "${CMAKE_CURRENT_BINARY_DIR}"
  PATH_VARS LGEKF_CONFIG_INCLUDE_DIR LGEKF_CONFIG_SHARED_LIBRARY LGEKF_CONFIG_STATIC_LIBRARY)
write_basic_package_version_file("${CMAKE_CURRENT_BINARY_DIR}/lgekfConfigVersion.cmake"
  COMPATIBILITY SameMinorVersion)

# pkg-config files locate the prefix from their own directory (${pcfiledir}).
file(RELATIVE_PATH LGEKF_PC_TO_PREFIX "/_prefix/${_lgekf_pc_dir}" "/_prefix")
string(REGEX REPLACE "/$" "" LGEKF_PC_TO_PREFIX "${LGEKF_PC_TO_PREFIX}")
configure_file(cmake/lgekf.pc.in "${CMAKE_CURRENT_BINARY_DIR}/install/lgekf.pc" @ONLY)
configure_file(cmake/lgekf-static.pc.in "${CMAKE_CURRENT_BINARY_DIR}/install/lgekf-static.pc" @ONLY)

install(FILES "${LGEKF_INCLUDE_DIR}/lgekf.h" DESTINATION "${CMAKE_INSTALL_INCLUDEDIR}")
install(FILES "${LGEKF_LIBRARY}" "${LGEKF_STATIC_LIBRARY}" DESTINATION "${CMAKE_INSTALL_LIBDIR}")
install(FILES "${CMAKE_CURRENT_BINARY_DIR}/install/lgekfConfig.cmake"
  "${CMAKE_CURRENT_BINARY_DIR}/lgekfConfigVersion.cmake" DESTINATION "${_lgekf_cmake_dir}")
install(FILES "${CMAKE_CURRENT_BINARY_DIR}/install/lgekf.pc"
  "${CMAKE_CURRENT_BINARY_DIR}/install/lgekf-static.pc" DESTINATION "${_lgekf_pc_dir}")
if(LGEKF_CLI)
  install(PROGRAMS "${LGEKF_CLI_PROGRAM}" DESTINATION "${CMAKE_INSTALL_BINDIR}")
endif()
# share/lgekf: fullbody.urdf and its marker layouts (the `builtin` model of the CLI), for C,
# Python and C# users to load with lgekf_model_from_urdf_file.
install(DIRECTORY "${LGEKF_ASSETS_DIR}/" DESTINATION "${CMAKE_INSTALL_DATADIR}/lgekf")

enable_testing()
if(NOT LGEKF_BUILD_TESTS)
  return()
endif()

# --- Rust: cargo test (unit, integration, doc and header tests) --------------------------------
# Its output goes to cargo-test.log as well, so scripts/test.sh can count the Rust tests inside.
if(LGEKF_CARGO_TEST AND CARGO)
  add_test(NAME cargo.test
    COMMAND sh "${CMAKE_CURRENT_SOURCE_DIR}/scripts/cargo_test.sh" "${CARGO}" "${CMAKE_CURRENT_BINARY_DIR}/cargo-test.log"
    WORKING_DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}")
  set_tests_properties(cargo.test PROPERTIES TIMEOUT 3600)
  # Formatting and lints of every crate and target: any rustfmt difference or clippy warning fails.
  add_test(NAME rust.fmt COMMAND "${CARGO}" fmt --all --check
    WORKING_DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}")
  add_test(NAME rust.clippy
    COMMAND "${CARGO}" clippy --workspace --all-targets --locked -- -D warnings
    WORKING_DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}")
  set_tests_properties(rust.clippy PROPERTIES TIMEOUT 3600)
elseif(LGEKF_CARGO_TEST)
  lgekf_missing("cargo (for the cargo.test)")
endif()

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
  set(_lgekf_py_env "LGEKF_LIBRARY=${LGEKF_LIBRARY};PYTHONPATH=${CMAKE_CURRENT_SOURCE_DIR}/bindings/python")
  if(LGEKF_CLI)
    list(APPEND _lgekf_py_env "LGEKF_BIN=${LGEKF_CLI_PROGRAM}")  # lgekf.track_files drives the CLI
  endif()
  set_tests_properties(python.pytest PROPERTIES ENVIRONMENT "${_lgekf_py_env}")
  # The README's C, Python and shell snippets as written (the Rust one is a doc test).
  add_test(NAME readme.snippets
    COMMAND bash "${CMAKE_CURRENT_SOURCE_DIR}/scripts/readme_snippets.sh" "${LGEKF_LIB_DIR}" "${LGEKF_PYTHON}"
    WORKING_DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}")
  set_tests_properties(readme.snippets PROPERTIES TIMEOUT 1800
    ENVIRONMENT "PYTHONPATH=${CMAKE_CURRENT_SOURCE_DIR}/bindings/python")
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

# --- packaging: install into a temporary prefix and build against it ----------------------------
if(LGEKF_PACKAGING_TEST)
  find_program(PKG_CONFIG_EXECUTABLE NAMES pkg-config pkgconf)
  find_program(READELF readelf)
  if(PKG_CONFIG_EXECUTABLE AND READELF)
    if(TARGET fk_compare)
      set(_lgekf_with_example 1)
    else()
      set(_lgekf_with_example 0)
    endif()
    add_test(NAME packaging.install
      COMMAND sh "${CMAKE_CURRENT_SOURCE_DIR}/tests/packaging/check_install.sh"
        "${CMAKE_CURRENT_SOURCE_DIR}" "${CMAKE_CURRENT_BINARY_DIR}" "${CMAKE_CURRENT_BINARY_DIR}/packaging"
        "${CMAKE_COMMAND}" "${CMAKE_C_COMPILER}" "${PKG_CONFIG_EXECUTABLE}" ${_lgekf_with_example}
        $<BOOL:${LGEKF_CLI}>)
    set_tests_properties(packaging.install PROPERTIES TIMEOUT 900)
  else()
    lgekf_missing("pkg-config and readelf (for packaging.install)")
  endif()
endif()
