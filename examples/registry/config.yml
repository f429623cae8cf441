# A lab's unit registry: Debian's docker-registry (the CNCF distribution registry), which any
# OCI registry can replace (Harbor, Zot, GitHub's or GitLab's container registries).
#   apt-get install docker-registry
#   docker-registry serve examples/registry/config.yml
# Users push and pull with TLS and basic credentials:
#   export SDKRE_REGISTRY_USER=alice SDKRE_REGISTRY_PASSWORD=...   (or `auths` in ~/.docker/config.json)
#   sdkre kb push U.wasm units.lab.example:5000/rewards/upright:v1
version: 0.1
log:
  level: info
storage:
  filesystem:
    rootdirectory: /var/lib/sdkre-registry
  delete:
    enabled: true
auth:
  htpasswd:
    realm: sdkre-units
    # bcrypt entries, one `user:hash` per line: htpasswd -B -c /etc/sdkre-registry/htpasswd alice
    path: /etc/sdkre-registry/htpasswd
http:
  addr: 0.0.0.0:5000
  # A certificate the users' machines trust; without TLS, sdkre talks plain HTTP only to loopback
  # registries, or to others with --plain-http.
  tls:
    certificate: /etc/sdkre-registry/tls.crt
    key: /etc/sdkre-registry/tls.key
  secret: change-me-to-a-long-random-string
