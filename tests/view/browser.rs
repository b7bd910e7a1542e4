//! The page in headless Chromium (Debian's), driven over the DevTools protocol.
