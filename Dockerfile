# One image for every PaaS service; the compose command picks the service (`paas router`, `paas planner`, ...).
#
#   docker build -t paas:latest .                                  # base python:3.11-slim
#   docker build --build-arg BASE_IMAGE=paas-base:bookworm .        # any Debian-like image with python3 + venv
#
# Offline builds: a ./wheels/ folder in the context (`pip download . "setuptools>=77" wheel -d wheels`)
# is installed from with --no-index (tests/compose/e2e.py does this; no registry or index needed).
# torch (when pyproject.toml lists it) is installed CPU-only: a plain `pip install torch` pulls a
# multi-GB CUDA build. Either have the CPU wheel in ./wheels/, or the build fetches it from PyTorch's
# CPU index (build arg TORCH_INDEX_URL, default https://download.pytorch.org/whl/cpu).
# Two stages: the wheels and the build tree stay in the first, the image keeps only the venv and the
# sources (~0.4 GB less).
ARG BASE_IMAGE=python:3.11-slim

FROM ${BASE_IMAGE} AS build
LABEL org.paas.project=paas
ARG TORCH_INDEX_URL=https://download.pytorch.org/whl/cpu
ENV PYTHONDONTWRITEBYTECODE=1 PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1 \
    VIRTUAL_ENV=/opt/venv PATH=/opt/venv/bin:$PATH
WORKDIR /opt/paas
COPY . .
RUN set -e; \
    python3 -m venv /opt/venv; \
    torch=$(python -c "import tomllib; d = tomllib.load(open('pyproject.toml', 'rb'))['project']['dependencies']; \
print(next((x for x in d if x.replace(' ', '').lower().startswith('torch=')), ''))"); \
    links=""; if [ -d wheels ]; then links="--no-index --find-links wheels"; fi; \
    if [ -n "$torch" ] && [ -n "$links" ]; then pip install $links "$torch"; \
    elif [ -n "$torch" ]; then pip install --index-url "$TORCH_INDEX_URL" "$torch"; fi; \
    pip install $links . ; \
    rm -rf wheels build *.egg-info

FROM ${BASE_IMAGE}
LABEL org.paas.project=paas
ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 VIRTUAL_ENV=/opt/venv PATH=/opt/venv/bin:$PATH
COPY --from=build /opt/venv /opt/venv
COPY --from=build /opt/paas /opt/paas
WORKDIR /opt/paas
RUN set -e; \
    (useradd --system --create-home --uid 10001 paas || adduser --system --home /home/paas --uid 10001 paas); \
    paas --help > /dev/null
USER paas
EXPOSE 7447
CMD ["paas", "--help"]
