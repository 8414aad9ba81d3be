"""The JSON API, one router per module, all under `/api/`."""
