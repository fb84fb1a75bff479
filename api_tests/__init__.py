"""Black-box tests of the HTTP API: they only speak HTTP to a server (API_URL, or one they start)."""
