# One image for every PaaS service; the compose command picks the service (`paas router`, `paas planner`).
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
WORKDIR /opt/paas
COPY . .
RUN pip install . && useradd --system --uid 10001 paas
USER paas
EXPOSE 7447
CMD ["paas", "--help"]
