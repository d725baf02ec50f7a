# CSV plus an MLflow run in a file store in RUN/mlruns/: `mlflow ui --backend-store-uri RUN/mlruns` (pip install 'unified[mlflow]').
name: mlflow
mlflow:
  enabled: true
