# Kubernetes deployment of the distributed mode on shared systems: job records and the object
# catalog in PostgreSQL (the cluster's, e.g. a managed instance, at avatar-postgres:5432),
# object bytes in an S3 bucket ("avatar"; --s3_endpoint for MinIO or another S3). One
# coordinator (StatefulSet; its volume is scratch space) and one Deployment per worker type,
# each reading and writing the bucket itself.
#   kubectl create secret generic avatar-internal --from-literal=token="$(openssl rand -hex 24)"
#   kubectl create secret generic avatar-pgpass \
#       --from-literal=pgpass="avatar-postgres:5432:avatar:avatar:$DB_PASSWORD"
#   kubectl create secret generic avatar-s3 --from-literal=AWS_ACCESS_KEY_ID=... \
#       --from-literal=AWS_SECRET_ACCESS_KEY=...
#   kubectl apply -f deploy/k8s/avatar.yaml
# Only the coordinator's Service is meant for clients; put TLS (--tls_cert/--tls_key) and
# --auth_tokens on it before exposing it beyond the cluster.
apiVersion: v1
kind: Service
metadata: {name: avatar-coordinator}
spec:
  selector: {app: avatar-coordinator}
  ports:
  - {name: grpc, port: 50051}

---
apiVersion: apps/v1
kind: StatefulSet
metadata: {name: avatar-coordinator}
spec:
  serviceName: avatar-coordinator
  replicas: 1
  selector:
    matchLabels: {app: avatar-coordinator}
  template:
    metadata:
      labels: {app: avatar-coordinator}
    spec:
      terminationGracePeriodSeconds: 120
      containers:
      - name: avatard
        image: avatard:latest
        args: [--mode=coordinator, '--listen=0.0.0.0:50051', '--job_store=postgresql://avatar@avatar-postgres:5432/avatar',
          '--object_store=s3://avatar/objects', '--s3_endpoint=https://s3.amazonaws.com', --s3_region=us-east-1,
          '--peers=ingestion=avatar-ingestion:50051,training=avatar-training:50051,appearance=avatar-appearance:50051,motion=avatar-motion:50051',
          --internal_token_file=/secrets/token]
        env:
        - {name: PGPASSFILE, value: /pgpass/pgpass}
        ports:
        - {containerPort: 50051}
        readinessProbe:
          grpc: {port: 50051}
        volumeMounts:
        - {name: data, mountPath: /data}
        - {name: internal, mountPath: /secrets, readOnly: true}
        - {name: pgpass, mountPath: /pgpass, readOnly: true}
        envFrom:
        - secretRef: {name: avatar-s3}
      volumes:
      - name: internal
        secret: {secretName: avatar-internal}
      - name: pgpass
        secret: {secretName: avatar-pgpass, defaultMode: 384}
  volumeClaimTemplates:
  - metadata: {name: data}
    spec:
      accessModes: [ReadWriteOnce]
      resources:
        requests: {storage: 100Gi}

---
apiVersion: v1
kind: Service
metadata: {name: avatar-ingestion}
spec:
  selector: {app: avatar-ingestion}
  ports:
  - {name: grpc, port: 50051}

---
apiVersion: apps/v1
kind: Deployment
metadata: {name: avatar-ingestion}
spec:
  replicas: 1
  selector:
    matchLabels: {app: avatar-ingestion}
  template:
    metadata:
      labels: {app: avatar-ingestion}
    spec:
      terminationGracePeriodSeconds: 120
      containers:
      - name: avatard
        image: avatard:latest
        args: [--mode=ingestion, '--listen=0.0.0.0:50051', '--job_store=postgresql://avatar@avatar-postgres:5432/avatar',
          '--object_store=s3://avatar/objects', '--s3_endpoint=https://s3.amazonaws.com', --s3_region=us-east-1,
          --internal_token_file=/secrets/token]
        ports:
        - {containerPort: 50051}
        readinessProbe:
          grpc: {port: 50051}
        resources:
          requests: {cpu: '2', memory: 4Gi}
        volumeMounts:
        - {name: internal, mountPath: /secrets, readOnly: true}
        - {name: pgpass, mountPath: /pgpass, readOnly: true}
        env:
        - {name: PGPASSFILE, value: /pgpass/pgpass}
        envFrom:
        - secretRef: {name: avatar-s3}
      volumes:
      - name: internal
        secret: {secretName: avatar-internal}
      - name: pgpass
        secret: {secretName: avatar-pgpass, defaultMode: 384}

---
apiVersion: v1
kind: Service
metadata: {name: avatar-training}
spec:
  selector: {app: avatar-training}
  ports:
  - {name: grpc, port: 50051}

---
apiVersion: apps/v1
kind: Deployment
metadata: {name: avatar-training}
spec:
  replicas: 1
  selector:
    matchLabels: {app: avatar-training}
  template:
    metadata:
      labels: {app: avatar-training}
    spec:
      terminationGracePeriodSeconds: 120
      containers:
      - name: avatard
        image: avatard:latest
        args: [--mode=training, '--listen=0.0.0.0:50051', '--job_store=postgresql://avatar@avatar-postgres:5432/avatar',
          '--object_store=s3://avatar/objects', '--s3_endpoint=https://s3.amazonaws.com', --s3_region=us-east-1,
          --internal_token_file=/secrets/token]
        ports:
        - {containerPort: 50051}
        readinessProbe:
          grpc: {port: 50051}
        resources:
          requests: {cpu: '8', memory: 16Gi}
        volumeMounts:
        - {name: internal, mountPath: /secrets, readOnly: true}
        - {name: pgpass, mountPath: /pgpass, readOnly: true}
        env:
        - {name: PGPASSFILE, value: /pgpass/pgpass}
        envFrom:
        - secretRef: {name: avatar-s3}
      volumes:
      - name: internal
        secret: {secretName: avatar-internal}
      - name: pgpass
        secret: {secretName: avatar-pgpass, defaultMode: 384}

---
apiVersion: v1
kind: Service
metadata: {name: avatar-appearance}
spec:
  selector: {app: avatar-appearance}
  ports:
  - {name: grpc, port: 50051}

---
apiVersion: apps/v1
kind: Deployment
metadata: {name: avatar-appearance}
spec:
  replicas: 1
  selector:
    matchLabels: {app: avatar-appearance}
  template:
    metadata:
      labels: {app: avatar-appearance}
    spec:
      terminationGracePeriodSeconds: 120
      containers:
      - name: avatard
        image: avatard:latest
        args: [--mode=appearance, '--listen=0.0.0.0:50051', '--job_store=postgresql://avatar@avatar-postgres:5432/avatar',
          '--object_store=s3://avatar/objects', '--s3_endpoint=https://s3.amazonaws.com', --s3_region=us-east-1,
          --internal_token_file=/secrets/token]
        ports:
        - {containerPort: 50051}
        readinessProbe:
          grpc: {port: 50051}
        resources:
          requests: {cpu: '2', memory: 4Gi}
        volumeMounts:
        - {name: internal, mountPath: /secrets, readOnly: true}
        - {name: pgpass, mountPath: /pgpass, readOnly: true}
        env:
        - {name: PGPASSFILE, value: /pgpass/pgpass}
        envFrom:
        - secretRef: {name: avatar-s3}
      volumes:
      - name: internal
        secret: {secretName: avatar-internal}
      - name: pgpass
        secret: {secretName: avatar-pgpass, defaultMode: 384}

---
apiVersion: v1
kind: Service
metadata: {name: avatar-motion}
spec:
  selector: {app: avatar-motion}
  ports:
  - {name: grpc, port: 50051}

---
apiVersion: apps/v1
kind: Deployment
metadata: {name: avatar-motion}
spec:
  replicas: 1
  selector:
    matchLabels: {app: avatar-motion}
  template:
    metadata:
      labels: {app: avatar-motion}
    spec:
      terminationGracePeriodSeconds: 120
      containers:
      - name: avatard
        image: avatard:latest
        args: [--mode=motion, '--listen=0.0.0.0:50051', '--job_store=postgresql://avatar@avatar-postgres:5432/avatar',
          '--object_store=s3://avatar/objects', '--s3_endpoint=https://s3.amazonaws.com', --s3_region=us-east-1,
          --internal_token_file=/secrets/token]
        ports:
        - {containerPort: 50051}
        readinessProbe:
          grpc: {port: 50051}
        resources:
          requests: {cpu: '2', memory: 4Gi}
        volumeMounts:
        - {name: internal, mountPath: /secrets, readOnly: true}
        - {name: pgpass, mountPath: /pgpass, readOnly: true}
        env:
        - {name: PGPASSFILE, value: /pgpass/pgpass}
        envFrom:
        - secretRef: {name: avatar-s3}
      volumes:
      - name: internal
        secret: {secretName: avatar-internal}
      - name: pgpass
        secret: {secretName: avatar-pgpass, defaultMode: 384}
