# A Kubernetes Indexed Job writing one dataset: pod i gets JOB_COMPLETION_INDEX=i, and
# demon-data writes that task's contiguous block of shards (and a partial manifest) into the
# shared volume. --num-tasks must equal spec.completions. A pod that fails is retried for its
# index only and resumes from its last complete shard. Afterwards, join the partial manifests:
#   kubectl apply -f deploy/kubernetes/indexed-job.yaml
#   kubectl wait --for=condition=complete job/demon-scenes11 --timeout=24h
#   kubectl apply -f deploy/kubernetes/merge-job.yaml
# The image is any image with `pip install demon-data[render]` (Python 3.11 for Blender's bpy).
apiVersion: batch/v1
kind: Job
metadata:
  name: demon-scenes11
spec:
  completionMode: Indexed
  completions: 32
  parallelism: 32
  backoffLimitPerIndex: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: render
          image: demon-data:latest
          command:
            - demon-data
            - render-scenes11
            - --n
            - "240000"
            - --seed
            - "0"
            - --out
            - /data/scenes11
            - --num-tasks
            - "32"
            - --workers
            - "8"
            - --quiet
          resources:
            requests: {cpu: "8", memory: 16Gi}
            limits: {memory: 16Gi}
          volumeMounts:
            - {name: data, mountPath: /data}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: demon-data}
