# m23_render: pictures of motion (docs/ARCHITECTURE.md): indexed-colour images, the 3D panel and
# the 2D views, written as GIF (giflib, Debian libgif-dev) and PNG (libpng-dev). Used by the apps
# (previews, m23-data render, the loss plot); above geometry (skeletons).
add_library(m23_render STATIC render.cpp render_views.cpp text.cpp)
target_link_libraries(m23_render PUBLIC m23_geometry m23_tensor)
find_package(GIF 5 REQUIRED)
find_package(PNG REQUIRED)
target_link_libraries(m23_render PRIVATE GIF::GIF PNG::PNG)
add_library(m23::render ALIAS m23_render)
