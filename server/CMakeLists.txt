# The server is built by the server issue; nothing here yet.
