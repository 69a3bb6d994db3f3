#!/usr/bin/env bash
# Checks the Kubernetes manifests against the API's schemas, offline: kubernetes-validate
# (from PyPI, in a virtual environment under target/) bundles them. --strict rejects fields
# the API does not know, so a misspelt key fails too.
#
#   docker/k8s/validate.sh [KUBERNETES_VERSION]     # default: the tool's newest
set -euo pipefail
cd "$(dirname "$0")/../.."

venv="target/k8s-validate"
tool="kubernetes-validate==1.37.0"
if ! "$venv/bin/kubernetes-validate" --version >/dev/null 2>&1; then
    if ! python3 -m venv "$venv" >/dev/null 2>&1; then
        # Debian keeps venv in its own package.
        sudo=""
        if [ "$(id -u)" -ne 0 ]; then sudo="sudo"; fi
        echo "k8s-validate: installing python3-venv" >&2
        $sudo apt-get update -qq
        DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq python3-venv >/dev/null
        rm -rf "$venv"
        python3 -m venv "$venv"
    fi
    "$venv/bin/pip" install --quiet --disable-pip-version-check "$tool"
fi

args=(--strict)
if [ $# -gt 0 ]; then args+=(--kubernetes-version "$1"); fi
# kustomization.yaml is kubectl's, not an API object: the schemas do not cover it.
manifests=()
for f in docker/k8s/*.yaml; do
    [ "$(basename "$f")" = kustomization.yaml ] || manifests+=("$f")
done
"$venv/bin/kubernetes-validate" "${args[@]}" "${manifests[@]}"
