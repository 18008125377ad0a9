# The example dispatcher on the Python client. Needs a Python base image
# (PYTHON_IMAGE, default python:3.11-slim) and PyPI for grpcio and protobuf.
ARG PYTHON_IMAGE=python:3.11-slim
FROM ${PYTHON_IMAGE}
COPY clients/python /src/clients/python
RUN pip install --no-cache-dir /src/clients/python && useradd --uid 10002 --no-create-home dispatcher
USER 10002
ENTRYPOINT ["python", "/src/clients/python/examples/dispatcher.py"]
