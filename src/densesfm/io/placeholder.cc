// PLACEHOLDER: replaced by the owner of this library.
namespace densesfm { void io_placeholder() {} }
