"""Imported by Python at start-up in the Hub tests' client processes (``PYTHONPATH``, see
``HubServer.env``): requests that huggingface_hub's httpx client sends to https://huggingface.co
whatever ``HF_ENDPOINT`` says go to the loopback Hub instead. LeRobot 0.7's model card, for one,
checks its YAML at ``https://huggingface.co/api/validate-yaml`` (``RepoCard.validate``)."""

import os

_endpoint = os.environ.get("HF_ENDPOINT", "")
if _endpoint.startswith("http://127.0.0.1"):
    try:
        import httpx
    except ImportError:  # huggingface_hub 0.x speaks requests, and never needs this
        httpx = None
    if httpx is not None:
        _send = httpx.Client.send

        def _send_to_loopback(self, request, **kwargs):
            if request.url.host == "huggingface.co":
                request.url = httpx.URL(_endpoint + request.url.raw_path.decode())
                request.headers["Host"] = request.url.netloc.decode()
            return _send(self, request, **kwargs)

        httpx.Client.send = _send_to_loopback
