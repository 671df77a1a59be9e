"""Schemathesis hooks for tests/schemathesis.rs (loaded with SCHEMATHESIS_HOOKS).

tus PATCH bodies are `application/offset+octet-stream` (tus 1.0), a media type Schemathesis has
no generator for: give it raw bytes, some starting like an MCAP file, most not.
"""

from hypothesis import strategies as st

import schemathesis

MCAP_MAGIC = b"\x89MCAP0\r\n"

schemathesis.openapi.media_type(
    "application/offset+octet-stream",
    st.one_of(
        st.binary(max_size=4096),
        st.binary(max_size=4096).map(lambda tail: MCAP_MAGIC + tail),
    ),
)
