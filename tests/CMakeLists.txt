find_package(GTest REQUIRED)
file(GLOB CLAYDEM_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
add_executable(claydem_tests ${CLAYDEM_TEST_SOURCES})
target_link_libraries(claydem_tests PRIVATE claydem_core GTest::gmock GTest::gtest GTest::gtest_main)
target_compile_definitions(claydem_tests PRIVATE CLAYDEM_BINARY="$<TARGET_FILE:claydem>")
add_dependencies(claydem_tests claydem)
include(GoogleTest)
# GPU-only tests live in test_gpu_*.cpp files, are named GPU*, and are labelled gpu (ctest -L gpu); without a
# GPU they skip, and CLAYDEM_REQUIRE_GPU=1 turns that skip into a failure.
gtest_discover_tests(claydem_tests DISCOVERY_TIMEOUT 60 TEST_FILTER "-GPU*" PROPERTIES LABELS cpu)
gtest_discover_tests(claydem_tests DISCOVERY_TIMEOUT 60 TEST_FILTER "GPU*" PROPERTIES LABELS gpu)

# Python checks run by ctest with Debian's python3 (where python3-h5py, python3-paraview and pybind11 modules
# install), not a python3 that PATH may put first.
find_program(CLAYDEM_PYTHON NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(NOT CLAYDEM_PYTHON)
  find_package(Python3 COMPONENTS Interpreter)
  set(CLAYDEM_PYTHON ${Python3_EXECUTABLE})
endif()
if(CLAYDEM_PYTHON)
  # run.xdmf against the XDMF schema and the HDF5 datasets it names; then through ParaView's reader (skipped,
  # exit 77, without python3-paraview).
  add_test(NAME XdmfSeries.Schema COMMAND ${CLAYDEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/python/check_run_xdmf.py
           $<TARGET_FILE:claydem> ${CMAKE_CURRENT_BINARY_DIR}/xdmf_schema)
  add_test(NAME XdmfSeries.ParaView COMMAND ${CLAYDEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/python/check_run_xdmf.py
           $<TARGET_FILE:claydem> ${CMAKE_CURRENT_BINARY_DIR}/xdmf_paraview --paraview)
  set_tests_properties(XdmfSeries.Schema XdmfSeries.ParaView PROPERTIES LABELS cpu SKIP_RETURN_CODE 77)
  # scripts/layer_void_ratio.py (and the validation report's layer column) on a run directory with known numbers.
  add_test(NAME Scripts.LayerVoidRatio COMMAND ${CLAYDEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/python/check_layer_void_ratio.py)
  set_tests_properties(Scripts.LayerVoidRatio PROPERTIES LABELS cpu)
  # scripts/weight_impact.py (docs/speed-accuracy.md, "Weight and impact speed") on run directories with known numbers.
  add_test(NAME Scripts.WeightImpact COMMAND ${CLAYDEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/python/check_weight_impact.py)
  set_tests_properties(Scripts.WeightImpact PROPERTIES LABELS cpu)
  # bench/loading_compare.py (docs/speed-accuracy.md, "The reference loading") on a page with known rows.
  add_test(NAME Scripts.LoadingCompare COMMAND ${CLAYDEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/python/check_loading_compare.py)
  set_tests_properties(Scripts.LoadingCompare PROPERTIES LABELS cpu)
  # docs/validation.md's claim and run tables are what issue 12's kept runs (bench/study_runs) give with this
  # build's analysis: the page says only what the runs measured.
  add_test(NAME Scripts.ValidationReportIsCurrent
           COMMAND env CLAYDEM=$<TARGET_FILE:claydem> PYTHON=${CLAYDEM_PYTHON} bash
                   ${PROJECT_SOURCE_DIR}/scripts/validation_report.sh --check)
  set_tests_properties(Scripts.ValidationReportIsCurrent PROPERTIES LABELS cpu)
endif()
if(CLAYDEM_PYTHON AND CLAYDEM_PYTHON_MODULE_DIR)
  # The Python module end to end: case, template, scene, run, snapshots, series, analysis.
  add_test(NAME PythonModule.EndToEnd COMMAND ${CLAYDEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/python/check_python_module.py
           ${CLAYDEM_PYTHON_MODULE_DIR} $<TARGET_FILE:claydem> ${CMAKE_CURRENT_BINARY_DIR}/python_module)
  # run() with a Python callback at checks: the quantities it sees, stopping by returning False, resuming.
  add_test(NAME PythonModule.Callback COMMAND ${CLAYDEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/python/check_python_callback.py
           ${CLAYDEM_PYTHON_MODULE_DIR} ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/python_callback)
  set_tests_properties(PythonModule.EndToEnd PythonModule.Callback PROPERTIES LABELS cpu)
  add_dependencies(claydem_tests claydem_python)
endif()
