//! (the usd writer)
