// placeholder until the viewer library lands
namespace haze::view { int placeholder = 0; }
