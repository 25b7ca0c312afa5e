apiVersion: 1
providers:
  - name: tandem
    folder: Tandem
    type: file
    allowUiUpdates: false
    options:
      path: /var/lib/grafana/dashboards
