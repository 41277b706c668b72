# haze::format — the asset contract. Depends on no other haze module; the
# only module that includes OpenVDB.
file(GLOB HAZE_FORMAT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(haze_format STATIC ${HAZE_FORMAT_SOURCES})
add_library(haze::format ALIAS haze_format)
target_include_directories(haze_format PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(haze_format PRIVATE OpenVDB::openvdb TBB::tbb Threads::Threads)
haze_target_defaults(haze_format)
