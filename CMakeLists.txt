cmake_minimum_required(VERSION 3.24)
project(claydem VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

include(CheckLanguage)
check_language(CUDA)
if(CMAKE_CUDA_COMPILER)
  set(_claydem_cuda_default ON)
else()
  set(_claydem_cuda_default OFF)
endif()
option(CLAYDEM_ENABLE_CUDA "Build the CUDA backend (on when nvcc is found)" ${_claydem_cuda_default})
option(CLAYDEM_ENABLE_TESTS "Build the GoogleTest suite" ON)
option(CLAYDEM_ENABLE_BENCH "Build the benchmarks" ON)
option(CLAYDEM_ENABLE_PYTHON "Build the Python module (python/, needs pybind11)" ON)
option(CLAYDEM_NATIVE "Optimise for the build machine's CPU (-march=native)" OFF)
# HIP: the GPU sources of kernels/cuda compiled by hipcc for AMD targets (compile check only: nothing AMD runs on
# this project's machines, and the library is not linked into claydem). .ci/run turns it on when hipcc is found.
# On by default where hipcc is installed, as the CUDA backend is where nvcc is.
find_program(CLAYDEM_HIPCC_FOUND hipcc)
if(CLAYDEM_HIPCC_FOUND)
  set(_claydem_hip_default ON)
else()
  set(_claydem_hip_default OFF)
endif()
option(CLAYDEM_ENABLE_HIP "Compile the GPU backend's sources with hipcc for AMD (CLAYDEM_HIP_ARCHITECTURES)"
       ${_claydem_hip_default})
set(CLAYDEM_HIP_ARCHITECTURES "gfx90a" CACHE STRING "AMD targets for the HIP compile (wave64: gfx9 / CDNA)")

find_package(OpenMP REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(fmt REQUIRED)
find_package(spdlog REQUIRED)
find_package(nlohmann_json 3.2 REQUIRED)
find_package(CLI11 CONFIG QUIET)
find_path(TOMLPP_INCLUDE_DIR toml++/toml.h REQUIRED)
if(NOT CLI11_FOUND)
  find_path(CLI11_INCLUDE_DIR CLI/CLI.hpp REQUIRED)
endif()

set(CLAYDEM_CXX_FLAGS -Wall -Wextra -Wno-unused-parameter)
if(CLAYDEM_NATIVE)
  list(APPEND CLAYDEM_CXX_FLAGS -march=native)
endif()

# --- compute backends -------------------------------------------------------------------------------
file(GLOB CLAYDEM_CPU_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/kernels/cpu/*.cpp)
add_library(claydem_kernels_cpu STATIC ${CLAYDEM_CPU_SOURCES})
target_include_directories(claydem_kernels_cpu PUBLIC ${PROJECT_SOURCE_DIR}/include)
target_link_libraries(claydem_kernels_cpu PUBLIC OpenMP::OpenMP_CXX)
target_compile_options(claydem_kernels_cpu PRIVATE ${CLAYDEM_CXX_FLAGS} -O3)
# The pair loop's branch-free kernel vectorises only if sqrt sets no errno and a masked division may be
# evaluated for every lane (no FP traps are enabled anywhere): neither flag changes a computed value.
set_source_files_properties(${PROJECT_SOURCE_DIR}/kernels/cpu/pair_forces.cpp PROPERTIES
                            COMPILE_OPTIONS "-fno-math-errno;-fno-trapping-math")

if(CLAYDEM_ENABLE_CUDA)
  # Before enable_language: afterwards CMake has filled in nvcc's own default (sm_75 for CUDA 13).
  # "90" = sm_90 machine code plus compute_90 PTX.
  if(NOT DEFINED CMAKE_CUDA_ARCHITECTURES OR CMAKE_CUDA_ARCHITECTURES STREQUAL "")
    set(CMAKE_CUDA_ARCHITECTURES 90)
  endif()
  enable_language(CUDA)
  find_package(CUDAToolkit REQUIRED)
  file(GLOB CLAYDEM_CUDA_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/kernels/cuda/*.cu
       ${PROJECT_SOURCE_DIR}/kernels/cuda/*.cpp)
  set(CMAKE_CUDA_STANDARD 17)
  set(CMAKE_CUDA_STANDARD_REQUIRED ON)
  add_library(claydem_kernels_cuda STATIC ${CLAYDEM_CUDA_SOURCES})
  # kernels/cuda/cuda_api.hpp (plain C++) is what tests and benchmarks include for the GPU-only options.
  target_include_directories(claydem_kernels_cuda PUBLIC ${PROJECT_SOURCE_DIR}/include ${PROJECT_SOURCE_DIR}/kernels/cuda)
  target_link_libraries(claydem_kernels_cuda PUBLIC CUDA::cudart)
  target_compile_options(claydem_kernels_cuda PRIVATE $<$<COMPILE_LANGUAGE:CUDA>:--expt-relaxed-constexpr -lineinfo>)
  set_target_properties(claydem_kernels_cuda PROPERTIES CUDA_SEPARABLE_COMPILATION OFF POSITION_INDEPENDENT_CODE ON)
endif()

if(CLAYDEM_ENABLE_HIP)
  # Debian's hipcc (a clang wrapper) with rocPRIM; one object per GPU source, then an archive. Not CMake's HIP
  # language: that needs a ROCm install layout Debian's packages do not provide.
  find_program(CLAYDEM_HIPCC hipcc REQUIRED)
  set(CLAYDEM_HIP_SOURCES cuda_backend.cu integrate.cu neighbours.cu pair_forces.cu rigid_pairs.cu)
  set(_hip_arch_flags)
  foreach(arch ${CLAYDEM_HIP_ARCHITECTURES})
    list(APPEND _hip_arch_flags --offload-arch=${arch})
  endforeach()
  set(_hip_objects)
  foreach(src ${CLAYDEM_HIP_SOURCES})
    get_filename_component(_stem ${src} NAME_WE)
    set(_obj ${PROJECT_BINARY_DIR}/hip/${_stem}.o)
    add_custom_command(OUTPUT ${_obj}
      COMMAND ${CLAYDEM_HIPCC} -x hip ${_hip_arch_flags} -std=c++17 -O3 -fPIC -Wno-unused-result
              -I${PROJECT_SOURCE_DIR}/include -I${PROJECT_SOURCE_DIR}/kernels/cuda
              -MD -MF ${_obj}.d -c ${PROJECT_SOURCE_DIR}/kernels/cuda/${src} -o ${_obj}
      DEPENDS ${PROJECT_SOURCE_DIR}/kernels/cuda/${src} DEPFILE ${_obj}.d
      COMMENT "hipcc ${src} (${CLAYDEM_HIP_ARCHITECTURES})" VERBATIM)
    list(APPEND _hip_objects ${_obj})
  endforeach()
  add_custom_command(OUTPUT ${PROJECT_BINARY_DIR}/hip/libclaydem_kernels_hip.a
    COMMAND ${CMAKE_AR} rcs ${PROJECT_BINARY_DIR}/hip/libclaydem_kernels_hip.a ${_hip_objects}
    DEPENDS ${_hip_objects} VERBATIM)
  add_custom_target(claydem_kernels_hip ALL DEPENDS ${PROJECT_BINARY_DIR}/hip/libclaydem_kernels_hip.a)
endif()

# --- host driver --------------------------------------------------------------------------------------
file(GLOB_RECURSE CLAYDEM_HOST_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/host/*.cpp)
list(FILTER CLAYDEM_HOST_SOURCES EXCLUDE REGEX ".*/host/main\\.cpp$")
if(NOT CLAYDEM_ENABLE_CUDA)
  list(APPEND CLAYDEM_HOST_SOURCES ${PROJECT_SOURCE_DIR}/kernels/no_cuda.cpp)
endif()
# The build's commit, for `claydem --version` and every run's provenance: `git describe --always --dirty`
# ("unknown" outside git), refreshed at every build (cmake/build_commit.cmake rewrites the file only when it changes).
set(CLAYDEM_COMMIT_SOURCE ${PROJECT_BINARY_DIR}/generated/build_commit.cpp)
execute_process(COMMAND ${CMAKE_COMMAND} -DSRC_DIR=${PROJECT_SOURCE_DIR} -DOUT=${CLAYDEM_COMMIT_SOURCE}
                -P ${PROJECT_SOURCE_DIR}/cmake/build_commit.cmake)
add_custom_target(claydem_build_commit
  COMMAND ${CMAKE_COMMAND} -DSRC_DIR=${PROJECT_SOURCE_DIR} -DOUT=${CLAYDEM_COMMIT_SOURCE}
          -P ${PROJECT_SOURCE_DIR}/cmake/build_commit.cmake
  BYPRODUCTS ${CLAYDEM_COMMIT_SOURCE}
  COMMENT "build commit")
if(CLAYDEM_ENABLE_CUDA)
  set(CLAYDEM_CUDA_BOOL true)
else()
  set(CLAYDEM_CUDA_BOOL false)
endif()
configure_file(${PROJECT_SOURCE_DIR}/host/build_info.cpp.in ${PROJECT_BINARY_DIR}/generated/build_info.cpp @ONLY)
list(APPEND CLAYDEM_HOST_SOURCES ${PROJECT_BINARY_DIR}/generated/build_info.cpp ${CLAYDEM_COMMIT_SOURCE})
add_library(claydem_core STATIC ${CLAYDEM_HOST_SOURCES})
add_dependencies(claydem_core claydem_build_commit)
target_include_directories(claydem_core PUBLIC ${PROJECT_SOURCE_DIR}/include ${PROJECT_SOURCE_DIR}/host
                           ${TOMLPP_INCLUDE_DIR} ${HDF5_C_INCLUDE_DIRS} ${HDF5_INCLUDE_DIRS})
if(CLI11_INCLUDE_DIR)
  target_include_directories(claydem_core PUBLIC ${CLI11_INCLUDE_DIR})
endif()
target_link_libraries(claydem_core PUBLIC claydem_kernels_cpu Eigen3::Eigen fmt::fmt spdlog::spdlog
                      nlohmann_json::nlohmann_json ${HDF5_C_LIBRARIES}
                      OpenMP::OpenMP_CXX)
target_compile_definitions(claydem_core PUBLIC CLAYDEM_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                           TOML_EXCEPTIONS=1)
target_compile_options(claydem_core PRIVATE ${CLAYDEM_CXX_FLAGS})
if(CLAYDEM_ENABLE_CUDA)
  target_link_libraries(claydem_core PUBLIC claydem_kernels_cuda)
  target_compile_definitions(claydem_core PUBLIC CLAYDEM_HAVE_CUDA=1)
endif()

add_executable(claydem host/main.cpp)
target_link_libraries(claydem PRIVATE claydem_core)
target_compile_options(claydem PRIVATE ${CLAYDEM_CXX_FLAGS})

# --- Python module (python/claydem_py.cpp): Debian's pybind11 and python3-dev --------------------------------
if(CLAYDEM_ENABLE_PYTHON)
  find_program(CLAYDEM_SYSTEM_PYTHON NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
  if(CLAYDEM_SYSTEM_PYTHON)
    set(Python_EXECUTABLE ${CLAYDEM_SYSTEM_PYTHON})
    set(PYTHON_EXECUTABLE ${CLAYDEM_SYSTEM_PYTHON})
  endif()
  find_package(pybind11 CONFIG QUIET)
endif()
if(CLAYDEM_ENABLE_PYTHON AND pybind11_FOUND)
  # The module links the static core, so the core is position independent.
  set_target_properties(claydem_core claydem_kernels_cpu PROPERTIES POSITION_INDEPENDENT_CODE ON)
  pybind11_add_module(claydem_python MODULE python/claydem_py.cpp)
  set_target_properties(claydem_python PROPERTIES OUTPUT_NAME claydem LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/python)
  target_link_libraries(claydem_python PRIVATE claydem_core)
  set(CLAYDEM_PYTHON_MODULE_DIR ${PROJECT_BINARY_DIR}/python)
endif()

# --- tests and benchmarks -----------------------------------------------------------------------------
if(CLAYDEM_ENABLE_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(CLAYDEM_ENABLE_BENCH)
  add_subdirectory(bench)
endif()
