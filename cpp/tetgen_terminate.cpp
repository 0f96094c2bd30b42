// Replacement for TetGen's terminatetetgen(), the only place libtet 1.5 throws.
//
// Debian's libtet 1.5.0 has the header's inline version: it calls m->freememory() and then
// throws the code, and unwinding runs ~tetgenmesh(), which frees the same pools again (the
// pointers are not reset): a double free, SIGSEGV. libtet calls the function through its
// PLT, so this strong definition in our binary interposes on the library's weak one, as long
// as the executable exports it (build.rs asks the linker to); tetgen_shim.cpp checks at run
// time that it does. Only throwing is correct here: ~tetgenmesh() releases the memory once.
//
// This file must not include tetgen.h, whose inline definition would clash with this one.

#include "tetgen_shim.h"

#include <dlfcn.h>

class tetgenmesh;

void terminatetetgen(tetgenmesh *, int code) { throw code; }

// Same address as the definition above, but hidden, so taking it never goes through the GOT
// (which, in a shared object that failed to export the symbol, would yield libtet's copy).
extern "C" void overmend_terminatetetgen_local(tetgenmesh *, int)
    __attribute__((visibility("hidden"), alias("_Z15terminatetetgenP10tetgenmeshi")));

namespace overmend {
namespace tetgen {

bool terminate_override_in_effect() noexcept {
  // The dynamic linker binds libtet's PLT slot by the same global lookup as RTLD_DEFAULT.
  void *bound = dlsym(RTLD_DEFAULT, "_Z15terminatetetgenP10tetgenmeshi");
  return bound != nullptr &&
         bound == reinterpret_cast<void *>(&overmend_terminatetetgen_local);
}

}  // namespace tetgen
}  // namespace overmend
