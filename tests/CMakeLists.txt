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
