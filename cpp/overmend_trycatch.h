// Replaces cxx's default exception catcher for every bridge that includes this header.
//
// cxx's generated wrappers are noexcept and its default catcher only handles std::exception;
// TetGen throws a bare int and anything else would reach std::terminate. Here every C++
// exception becomes a Rust Err: CGAL's (std::logic_error subclasses) carry their what(),
// an int is encoded as "overmend-int:<code>" for kernels/ffi_support.rs to decode.
#pragma once
#include <exception>
#include <new>
#include <string>

namespace rust {
namespace behavior {
template <typename Try, typename Fail>
static void trycatch(Try &&func, Fail &&fail) noexcept try {
  func();
} catch (const std::bad_alloc &) {
  fail("overmend-bad-alloc: out of memory");
} catch (const std::exception &e) {
  fail(e.what());
} catch (int code) {
  fail(("overmend-int:" + std::to_string(code)).c_str());
} catch (...) {
  fail("overmend-unknown: unknown C++ exception");
}
}  // namespace behavior
}  // namespace rust
