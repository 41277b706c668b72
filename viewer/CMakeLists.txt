# haze::view — inspection, rendering from the fields, reference rendering,
# comparison. Depends on haze::format and haze::scene; the only module that
# includes OpenEXR.

# Image files (EXR and PNG, haze/view/image.h) on their own, so that the EXR
# reader's fuzz target builds without the rest of the viewer.
add_library(haze_view_image STATIC ${CMAKE_CURRENT_SOURCE_DIR}/src/image_io.cpp)
target_include_directories(haze_view_image PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(haze_view_image PUBLIC haze_format PRIVATE OpenEXR::OpenEXR Imath::Imath PNG::PNG)
haze_target_defaults(haze_view_image)

file(GLOB HAZE_VIEW_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
list(REMOVE_ITEM HAZE_VIEW_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/src/image_io.cpp)
add_library(haze_view STATIC ${HAZE_VIEW_SOURCES})
add_library(haze::view ALIAS haze_view)
target_include_directories(haze_view PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include PRIVATE ${CMAKE_SOURCE_DIR}/cli)
target_link_libraries(haze_view PUBLIC haze_format haze_scene haze_view_image
  PRIVATE CLI11::CLI11 nlohmann_json::nlohmann_json TBB::tbb Threads::Threads)
haze_target_defaults(haze_view)

add_executable(haze-view ${CMAKE_CURRENT_SOURCE_DIR}/tools/haze_view_main.cpp)
target_link_libraries(haze-view PRIVATE haze_view nlohmann_json::nlohmann_json CLI11::CLI11)
haze_target_defaults(haze-view)
