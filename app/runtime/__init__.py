"""The runtime: the designer's and the API's one session, and the live drive session."""
