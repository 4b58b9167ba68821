# Built by deploy/build-image.sh from a staged root file system (the binary and what ldd
# says it loads); nothing is pulled.
FROM scratch
COPY . /
ENV TMPDIR=/tmp
WORKDIR /
ENTRYPOINT ["/armprior"]
