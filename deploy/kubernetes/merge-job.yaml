# Joins the partial manifests of deploy/kubernetes/indexed-job.yaml and verifies the result.
apiVersion: batch/v1
kind: Job
metadata:
  name: demon-scenes11-merge
spec:
  backoffLimit: 1
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: demon-data:latest
          command: ["sh", "-c", "demon-data merge /data/scenes11 && demon-data verify /data/scenes11 --quiet"]
          volumeMounts:
            - {name: data, mountPath: /data}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: demon-data}
