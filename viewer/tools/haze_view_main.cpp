#include <cstdio>
#include "haze/format/version.h"
int main() { std::printf("haze-view %s\n", haze::kHazeVersion); return 0; }
