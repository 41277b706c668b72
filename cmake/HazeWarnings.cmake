# haze_target_defaults(<target>): warnings on, shared include layout.
function(haze_target_defaults target)
  # -Wno-psabi: GCC notes that 64-byte vector arguments changed ABI in GCC 4.6
  # (the renderer's AVX-512 clones); nothing crosses a library boundary by value.
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wno-psabi)
  if(HAZE_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
  if(HAZE_SANITIZE AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    # GCC 12 reports false -Wmaybe-uninitialized inside libstdc++'s <regex>
    # and <functional> when ASan instruments them; the Release build keeps the warning.
    target_compile_options(${target} PRIVATE -Wno-maybe-uninitialized)
  endif()
endfunction()
option(HAZE_WERROR "Treat warnings as errors" OFF)

set(HAZE_SANITIZE "" CACHE STRING "Sanitizers to build with (e.g. address,undefined)")
if(HAZE_SANITIZE)
  add_compile_options(-fsanitize=${HAZE_SANITIZE} -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=${HAZE_SANITIZE})
  # One check stays recoverable so .ci/ubsan-suppressions.txt can silence
  # oneTBB's misaligned sentinel downcast; UBSAN_OPTIONS=halt_on_error=1
  # (the asan test preset, .ci/sanitize, .ci/fuzz) still stops on any other.
  if(HAZE_SANITIZE MATCHES "undefined")
    add_compile_options(-fsanitize-recover=alignment)
  endif()
endif()
