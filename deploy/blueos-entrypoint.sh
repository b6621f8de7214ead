#!/bin/sh
# The entry point of the selos image (the repository's Dockerfile, docs/BLUEOS.md).
#
# BlueOS creates the extension's folder on the vehicle (the bind mounted at /data) as root
# the first time the container starts. Started as root, this hands that folder to the
# unprivileged `selos` user, then drops root for good (no capabilities kept) and runs the
# command as that user; started as any other user it runs the command as it is.
set -eu
if [ "$(id -u)" = 0 ]; then
    mkdir -p /data/logs
    chown -R selos:selos /data
    exec setpriv --reuid=selos --regid=selos --init-groups --inh-caps=-all --bounding-set=-all -- "$@"
fi
exec "$@"
