// Placeholder so the api library has a translation unit before its first real source lands.
namespace d4gr::api { int api_placeholder() { return 0; } }
