# Every third-party library comes from Debian 12's packages (see README).
# TBB must be found in CONFIG mode before OpenVDB: OpenVDB's bundled FindTBB
# defines a lone TBB::tbb that a later CONFIG find refuses to extend.
find_package(TBB 2021 REQUIRED CONFIG)
find_package(embree 3.13 REQUIRED CONFIG)
list(APPEND CMAKE_MODULE_PATH /usr/lib/x86_64-linux-gnu/cmake/OpenVDB)
find_package(OpenVDB 10 REQUIRED)
find_package(CGAL 5.5 REQUIRED CONFIG)
find_package(Imath 3.1 REQUIRED CONFIG)
find_package(OpenEXR 3.1 REQUIRED CONFIG)
find_package(TinyGLTF 2.7 REQUIRED CONFIG)
find_package(nlohmann_json 3.11 REQUIRED CONFIG)
find_package(PNG REQUIRED)
find_package(CLI11 2 REQUIRED CONFIG)
find_package(Threads REQUIRED)
# SHA-256 (format/src/hash.cpp): libcrypto's EVP, which uses the CPU's SHA extensions.
find_package(OpenSSL 3 REQUIRED COMPONENTS Crypto)
# Vector atan2/ln for the batched field evaluation (format/src/kernels/), one
# entry point per ISA level.
find_package(PkgConfig REQUIRED)
pkg_check_modules(SLEEF REQUIRED IMPORTED_TARGET sleef)
if(HAZE_BUILD_TESTS)
  find_package(GTest REQUIRED CONFIG)
endif()
if(HAZE_BUILD_BENCH)
  find_package(benchmark REQUIRED CONFIG)
endif()
